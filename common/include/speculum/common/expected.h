#pragma once
// Expected-style results for recoverable failures (network, file, config). The error text names
// `Class::method` and the offending input so a user can act on it without a debugger.

#include "speculum/common/check.h"

#include <optional>
#include <string>
#include <utility>
#include <variant>

namespace speculum {

struct Error {
    std::string message;
};

inline Error makeError(std::string message) {
    return Error{std::move(message)};
}

template <typename T> class [[nodiscard]] Expected {
public:
    Expected(T value) : mData(std::in_place_index<0>, std::move(value)) {}
    Expected(Error error) : mData(std::in_place_index<1>, std::move(error)) {}

    bool ok() const { return mData.index() == 0; }
    explicit operator bool() const { return ok(); }

    T& value() & {
        SPECULUM_CHECK(ok()) << "Expected::value on an error: " << error().message;
        return std::get<0>(mData);
    }
    const T& value() const& {
        SPECULUM_CHECK(ok()) << "Expected::value on an error: " << error().message;
        return std::get<0>(mData);
    }
    T&& value() && {
        SPECULUM_CHECK(ok()) << "Expected::value on an error: " << error().message;
        return std::get<0>(std::move(mData));
    }
    T* operator->() { return &value(); }
    const T* operator->() const { return &value(); }
    T& operator*() & { return value(); }
    const T& operator*() const& { return value(); }

    const Error& error() const {
        SPECULUM_CHECK(!ok()) << "Expected::error on a value";
        return std::get<1>(mData);
    }

private:
    std::variant<T, Error> mData;
};

template <> class [[nodiscard]] Expected<void> {
public:
    Expected() = default;
    Expected(Error error) : mError(std::move(error)) {}
    bool ok() const { return !mError.has_value(); }
    explicit operator bool() const { return ok(); }
    const Error& error() const {
        SPECULUM_CHECK(!ok()) << "Expected::error on a value";
        return *mError;
    }

private:
    std::optional<Error> mError;
};

using Status = Expected<void>;

} // namespace speculum

// Returns the error of a failed Status or Expected from the enclosing function, whose return
// type must accept an Error. Parsers and decoders check dozens of fields; an if-block per field
// would bury the schema.
#define SPECULUM_TRY(expr)                                                                         \
    do {                                                                                           \
        if (const auto& speculumTryStatus_ = (expr); !speculumTryStatus_) {                        \
            return speculumTryStatus_.error();                                                     \
        }                                                                                          \
    } while (false)
