#pragma once
// Contract checks. A failed SPECULUM_CHECK is a programming error, not a recoverable failure:
// it throws speculum::ContractViolation (so tests can assert on it) carrying file, line, the
// condition and the streamed message. Recoverable failures use speculum::Expected instead.

#include <sstream>
#include <stdexcept>
#include <string>

namespace speculum {

class ContractViolation : public std::logic_error {
public:
    using std::logic_error::logic_error;
};

namespace detail {
class CheckFailure {
public:
    CheckFailure(const char* file, int line, const char* cond) {
        mStream << file << ":" << line << ": check failed: " << cond << ": ";
    }
    template <typename T> CheckFailure& operator<<(const T& v) {
        mStream << v;
        return *this;
    }
    [[noreturn]] void raise() const { throw ContractViolation(mStream.str()); }

private:
    std::ostringstream mStream;
};

// Lets `SPECULUM_CHECK(c) << a << b;` throw at the end of the full expression.
struct CheckVoidify {
    [[noreturn]] void operator&(CheckFailure& f) const { f.raise(); }
    [[noreturn]] void operator&(CheckFailure&& f) const { f.raise(); }
};
} // namespace detail

} // namespace speculum

// Not parenthesised on purpose: `SPECULUM_CHECK(c) << msg` must bind the stream to the failure.
// NOLINTBEGIN(bugprone-macro-parentheses)
#define SPECULUM_CHECK(cond)                                                                       \
    (cond) ? (void)0                                                                               \
           : ::speculum::detail::CheckVoidify() &                                                  \
                 ::speculum::detail::CheckFailure(__FILE__, __LINE__, #cond)
// NOLINTEND(bugprone-macro-parentheses)
