#include "speculum/common/toml_reader.h"

#include <toml++/toml.h>

#include <glm/glm.hpp>

#include <algorithm>
#include <charconv>
#include <cmath>
#include <limits>
#include <optional>
#include <set>
#include <sstream>

namespace speculum {

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

const char* typeName(const toml::node& node) {
    switch (node.type()) {
    case toml::node_type::table:
        return "a table";
    case toml::node_type::array:
        return "an array";
    case toml::node_type::string:
        return "a string";
    case toml::node_type::integer:
        return "an integer";
    case toml::node_type::floating_point:
        return "a floating-point number";
    case toml::node_type::boolean:
        return "a boolean";
    case toml::node_type::date:
        return "a date";
    case toml::node_type::time:
        return "a time";
    case toml::node_type::date_time:
        return "a date-time";
    default:
        return "nothing";
    }
}

std::optional<double> numberOf(const toml::node& node) {
    if (const auto* f = node.as_floating_point()) {
        return f->get();
    }
    if (const auto* i = node.as_integer()) {
        return static_cast<double>(i->get());
    }
    return std::nullopt;
}

} // namespace

std::string formatShortest(double v) {
    if (std::isnan(v)) {
        return "nan";
    }
    if (std::isinf(v)) {
        return v > 0 ? "inf" : "-inf";
    }
    // 32 bytes hold the longest shortest-round-trip double, "-2.2250738585072014e-308".
    char buf[32];
    auto res = std::to_chars(buf, buf + sizeof(buf), v);
    return std::string(buf, res.ptr);
}

TomlRange TomlRange::positive() {
    return {0.0, kInf, true, false};
}

TomlRange TomlRange::any() {
    return {-kInf, kInf, false, false};
}

struct TomlTable::Document {
    toml::table root;
    std::string prefix; // "<who> (<origin>): "
    TomlWording wording = TomlWording::Plain;
};

struct TomlTable::Impl {
    std::shared_ptr<const Document> doc;
    const toml::table* table = nullptr; // nullptr: an absent sub-table
    std::string path;
    std::set<std::string, std::less<>> seen;

    std::string dotted(std::string_view key) const {
        return path.empty() ? std::string(key) : path + "." + std::string(key);
    }
    std::string name(const std::string& full) const {
        return doc->wording == TomlWording::Quoted ? "'" + full + "'" : full;
    }
    Error error(const std::string& what) const { return makeError(doc->prefix + what); }
    Error missing(std::string_view key) const {
        const std::string full = dotted(key);
        return error(doc->wording == TomlWording::Quoted ? "missing key '" + full + "'"
                                                         : full + " is missing");
    }

    // Records the key as read; nullptr when absent.
    const toml::node* lookup(std::string_view key) {
        if (!table) {
            return nullptr;
        }
        seen.emplace(key);
        return table->get(key);
    }
    // Absent and optional: nullptr without error; absent and required: the error.
    Expected<const toml::node*> find(std::string_view key, TomlNeed need) {
        const toml::node* node = lookup(key);
        if (!node && need == TomlNeed::Required) {
            return missing(key);
        }
        return node;
    }

    // `element`: a vector component, whose name already carries its index.
    Expected<double> number(const toml::node& node, const std::string& full, bool element) const {
        std::optional<double> v = numberOf(node);
        if (!v) {
            return error(name(full) + " must be a number, got " + typeName(node));
        }
        if (!std::isfinite(*v)) {
            if (doc->wording == TomlWording::Quoted) {
                return error(name(full) + " is not finite");
            }
            return error(element ? full + " must be finite, got " + formatShortest(*v)
                                 : full + " = " + formatShortest(*v) + " must be finite");
        }
        return *v;
    }

    Status checkRange(const std::string& full, double v, const TomlRange& r) const {
        const bool low = r.loOpen ? !(v > r.lo) : !(v >= r.lo);
        const bool high = r.hiOpen ? !(v < r.hi) : !(v <= r.hi);
        if (!low && !high) {
            return {};
        }
        const std::string head = name(full) + " = " + formatShortest(v);
        // A one-sided bound reads better as a comparison than as an interval ending in inf.
        if (std::isinf(r.hi)) {
            return error(head + (r.loOpen ? " must be greater than " : " must be at least ") +
                         formatShortest(r.lo));
        }
        if (std::isinf(r.lo)) {
            return error(head + (r.hiOpen ? " must be less than " : " must be at most ") +
                         formatShortest(r.hi));
        }
        return error(head + " outside " + (r.loOpen ? "(" : "[") + formatShortest(r.lo) + ", " +
                     formatShortest(r.hi) + (r.hiOpen ? ")" : "]"));
    }

    Expected<glm::dvec3> vec3(const toml::node& node, const std::string& full,
                              const TomlRange& range) const {
        const toml::array* arr = node.as_array();
        if (!arr || arr->size() != 3) {
            return error(
                name(full) + " must be an array of 3 numbers (exactly 3), got " +
                (arr ? "an array of " + std::to_string(arr->size()) : std::string(typeName(node))));
        }
        glm::dvec3 v(0.0);
        for (int i = 0; i < 3; ++i) {
            const std::string element = full + "[" + std::to_string(i) + "]";
            Expected<double> e = number(*arr->get(static_cast<size_t>(i)), element, true);
            if (!e) {
                return e.error();
            }
            SPECULUM_TRY(checkRange(element, *e, range));
            v[i] = *e;
        }
        return v;
    }
};

TomlTable::TomlTable(std::shared_ptr<Impl> impl) : mImpl(std::move(impl)) {}

Expected<TomlTable> TomlTable::parse(const std::string& text, const std::string& who,
                                     const std::string& origin, TomlWording wording) {
    auto doc = std::make_shared<Document>();
    doc->prefix = who + " (" + origin + "): ";
    doc->wording = wording;
    auto syntaxError = [&](const toml::parse_error& e) {
        // origin:line:column is what editors and terminals jump to.
        std::ostringstream msg;
        msg << doc->prefix << "TOML syntax error at " << origin << ":" << e.source().begin.line
            << ":" << e.source().begin.column << " (line " << e.source().begin.line << ", column "
            << e.source().begin.column << "): " << e.description();
        return makeError(msg.str());
    };
#if TOML_EXCEPTIONS
    try {
        doc->root = toml::parse(text, origin);
    } catch (const toml::parse_error& e) {
        return syntaxError(e);
    }
#else
    toml::parse_result result = toml::parse(text, origin);
    if (!result) {
        return syntaxError(result.error());
    }
    doc->root = std::move(result).table();
#endif
    auto impl = std::make_shared<Impl>();
    impl->table = &doc->root;
    impl->doc = std::move(doc);
    return TomlTable(std::move(impl));
}

bool TomlTable::present() const {
    return mImpl->table != nullptr;
}

bool TomlTable::has(std::string_view key) const {
    return mImpl->table && mImpl->table->contains(key);
}

bool TomlTable::isTable(std::string_view key) const {
    const toml::node* node = mImpl->lookup(key);
    return node && node->is_table();
}

std::string TomlTable::keyName(std::string_view key) const {
    return mImpl->name(mImpl->dotted(key));
}

Error TomlTable::error(const std::string& what) const {
    return mImpl->error(what);
}

Status TomlTable::getString(std::string_view key, std::string& out, TomlNeed need) {
    Expected<const toml::node*> node = mImpl->find(key, need);
    if (!node || !*node) {
        return node ? Status{} : Status{node.error()};
    }
    if (!(*node)->is_string()) {
        return error(keyName(key) + " must be a string, got " + typeName(**node));
    }
    out = (*node)->as_string()->get();
    return {};
}

Status TomlTable::getNonEmptyString(std::string_view key, std::string& out, TomlNeed need) {
    std::string v = out;
    SPECULUM_TRY(getString(key, v, need));
    if (has(key) && v.empty()) {
        return error(keyName(key) + " must not be empty");
    }
    out = std::move(v);
    return {};
}

Status TomlTable::getBool(std::string_view key, bool& out, TomlNeed need) {
    Expected<const toml::node*> node = mImpl->find(key, need);
    if (!node || !*node) {
        return node ? Status{} : Status{node.error()};
    }
    if (!(*node)->is_boolean()) {
        return error(keyName(key) + " must be true or false, got " + typeName(**node));
    }
    out = (*node)->as_boolean()->get();
    return {};
}

Status TomlTable::getInt64(std::string_view key, std::int64_t& out, std::int64_t lo,
                           std::int64_t hi, TomlNeed need) {
    Expected<const toml::node*> node = mImpl->find(key, need);
    if (!node || !*node) {
        return node ? Status{} : Status{node.error()};
    }
    if (!(*node)->is_integer()) {
        return error(keyName(key) + " must be an integer, got " + typeName(**node));
    }
    const std::int64_t v = (*node)->as_integer()->get();
    if (v < lo || v > hi) {
        return error(keyName(key) + " = " + std::to_string(v) + " outside " + std::to_string(lo) +
                     ".." + std::to_string(hi));
    }
    out = v;
    return {};
}

Status TomlTable::getInt(std::string_view key, int& out, int lo, int hi, TomlNeed need) {
    std::int64_t v = out;
    SPECULUM_TRY(getInt64(key, v, lo, hi, need));
    out = static_cast<int>(v);
    return {};
}

Status TomlTable::getNumber(std::string_view key, double& out, TomlRange range, TomlNeed need) {
    Expected<const toml::node*> node = mImpl->find(key, need);
    if (!node || !*node) {
        return node ? Status{} : Status{node.error()};
    }
    const std::string full = mImpl->dotted(key);
    Expected<double> v = mImpl->number(**node, full, false);
    if (!v) {
        return v.error();
    }
    SPECULUM_TRY(mImpl->checkRange(full, *v, range));
    out = *v;
    return {};
}

Status TomlTable::getNumber(std::string_view key, float& out, TomlRange range, TomlNeed need) {
    double v = out;
    SPECULUM_TRY(getNumber(key, v, range, need));
    out = static_cast<float>(v);
    return {};
}

Status TomlTable::getVec3(std::string_view key, glm::dvec3& out, TomlRange range, TomlNeed need) {
    Expected<const toml::node*> node = mImpl->find(key, need);
    if (!node || !*node) {
        return node ? Status{} : Status{node.error()};
    }
    Expected<glm::dvec3> v = mImpl->vec3(**node, mImpl->dotted(key), range);
    if (!v) {
        return v.error();
    }
    out = *v;
    return {};
}

Status TomlTable::getVec3(std::string_view key, glm::vec3& out, TomlRange range, TomlNeed need) {
    glm::dvec3 v(out);
    SPECULUM_TRY(getVec3(key, v, range, need));
    out = glm::vec3(v);
    return {};
}

Status TomlTable::getRows3(std::string_view key, std::array<glm::dvec3, 3>& rows, TomlNeed need) {
    Expected<const toml::node*> node = mImpl->find(key, need);
    if (!node || !*node) {
        return node ? Status{} : Status{node.error()};
    }
    const toml::array* arr = (*node)->as_array();
    if (!arr || arr->size() != 3) {
        return error(keyName(key) + " must be 3 rows of 3 numbers");
    }
    std::array<glm::dvec3, 3> v{};
    for (size_t i = 0; i < 3; ++i) {
        Expected<glm::dvec3> row = mImpl->vec3(
            *arr->get(i), mImpl->dotted(key) + "[" + std::to_string(i) + "]", TomlRange::any());
        if (!row) {
            return row.error();
        }
        v[i] = *row;
    }
    rows = v;
    return {};
}

Expected<TomlTable> TomlTable::table(std::string_view key, TomlNeed need) {
    Expected<const toml::node*> node = mImpl->find(key, need);
    if (!node) {
        return node.error();
    }
    auto impl = std::make_shared<Impl>();
    impl->doc = mImpl->doc;
    impl->path = mImpl->dotted(key);
    if (*node) {
        if (!(*node)->is_table()) {
            return error(keyName(key) + " must be a table, got " + typeName(**node));
        }
        impl->table = (*node)->as_table();
    }
    return TomlTable(std::move(impl));
}

Expected<std::vector<TomlTable>> TomlTable::tableArray(std::string_view key) {
    std::vector<TomlTable> out;
    const toml::node* node = mImpl->lookup(key);
    if (!node) {
        return out;
    }
    const std::string full = mImpl->dotted(key);
    const toml::array* arr = node->as_array();
    if (!arr) {
        return error(mImpl->name(full) + " must be an array of tables ([[" + full + "]]), got " +
                     typeName(*node));
    }
    for (size_t i = 0; i < arr->size(); ++i) {
        const std::string entry = full + "[" + std::to_string(i) + "]";
        const toml::table* t = arr->get(i)->as_table();
        if (!t) {
            return error(mImpl->name(entry) + " must be a table, got " + typeName(*arr->get(i)));
        }
        auto impl = std::make_shared<Impl>();
        impl->doc = mImpl->doc;
        impl->table = t;
        impl->path = entry;
        out.push_back(TomlTable(std::move(impl)));
    }
    return out;
}

Status TomlTable::allowOnly(std::initializer_list<std::string_view> keys) const {
    if (!mImpl->table) {
        return {};
    }
    for (auto&& [key, node] : *mImpl->table) {
        (void)node;
        if (std::find(keys.begin(), keys.end(), key.str()) == keys.end()) {
            return error("unknown key '" + mImpl->dotted(key.str()) + "'");
        }
    }
    return {};
}

Status TomlTable::checkNoUnknownKeys() const {
    if (!mImpl->table) {
        return {};
    }
    for (auto&& [key, node] : *mImpl->table) {
        (void)node;
        if (!mImpl->seen.contains(key.str())) {
            return error("unknown key '" + mImpl->dotted(key.str()) + "'");
        }
    }
    return {};
}

} // namespace speculum
