#include "toml_reader.h"

#include <sstream>

namespace speculum::detail {

namespace {
std::string typeName(const toml::node& n) {
    switch (n.type()) {
    case toml::node_type::string:
        return "a string";
    case toml::node_type::integer:
        return "an integer";
    case toml::node_type::floating_point:
        return "a number";
    case toml::node_type::boolean:
        return "a boolean";
    case toml::node_type::array:
        return "an array";
    case toml::node_type::table:
        return "a table";
    default:
        return "a date/time";
    }
}

std::string fmt(double v) {
    std::ostringstream s;
    s.precision(17);
    s << v;
    return s.str();
}
} // namespace

const toml::node* TomlTable::node(const std::string& key) {
    if (!mTable) {
        return nullptr;
    }
    mSeen.insert(key);
    return mTable->get(key);
}

Status TomlTable::getString(const std::string& key, std::string& out) {
    const toml::node* n = node(key);
    if (!n) {
        return {};
    }
    if (!n->is_string()) {
        return error(keyName(key) + " must be a string, not " + typeName(*n));
    }
    out = *n->value<std::string>();
    return {};
}

Status TomlTable::getBool(const std::string& key, bool& out) {
    const toml::node* n = node(key);
    if (!n) {
        return {};
    }
    if (!n->is_boolean()) {
        return error(keyName(key) + " must be true or false, not " + typeName(*n));
    }
    out = *n->value<bool>();
    return {};
}

Status TomlTable::getInt(const std::string& key, int& out, int lo, int hi) {
    const toml::node* n = node(key);
    if (!n) {
        return {};
    }
    if (!n->is_integer()) {
        return error(keyName(key) + " must be an integer, not " + typeName(*n));
    }
    auto v = *n->value<std::int64_t>();
    if (v < lo || v > hi) {
        return error(keyName(key) + " = " + std::to_string(v) + " is outside [" +
                     std::to_string(lo) + ", " + std::to_string(hi) + "]");
    }
    out = static_cast<int>(v);
    return {};
}

Status TomlTable::getDouble(const std::string& key, double& out, double lo, double hi) {
    const toml::node* n = node(key);
    if (!n) {
        return {};
    }
    if (!n->is_number()) {
        return error(keyName(key) + " must be a number, not " + typeName(*n));
    }
    double v = *n->value<double>();
    if (!std::isfinite(v)) {
        return error(keyName(key) + " must be finite, got " + fmt(v));
    }
    if (v < lo || v > hi) {
        return error(keyName(key) + " = " + fmt(v) + " is outside [" + fmt(lo) + ", " + fmt(hi) +
                     "]");
    }
    out = v;
    return {};
}

Status TomlTable::getFloat(const std::string& key, float& out, float lo, float hi) {
    double v = out;
    if (auto s = getDouble(key, v, lo, hi); !s) {
        return s;
    }
    out = static_cast<float>(v);
    return {};
}

Status TomlTable::getVec3(const std::string& key, glm::dvec3& out) {
    const toml::node* n = node(key);
    if (!n) {
        return {};
    }
    const toml::array* a = n->as_array();
    if (!a || a->size() != 3) {
        return error(keyName(key) + " must be an array of 3 numbers");
    }
    glm::dvec3 v;
    for (int i = 0; i < 3; ++i) {
        const toml::node& e = *a->get(static_cast<size_t>(i));
        if (!e.is_number()) {
            return error(keyName(key) + "[" + std::to_string(i) + "] must be a number, not " +
                         typeName(e));
        }
        v[i] = *e.value<double>();
        if (!std::isfinite(v[i])) {
            return error(keyName(key) + "[" + std::to_string(i) + "] must be finite, got " +
                         fmt(v[i]));
        }
    }
    out = v;
    return {};
}

Status TomlTable::getVec3(const std::string& key, glm::vec3& out, float lo, float hi) {
    glm::dvec3 v(out);
    if (auto s = getVec3(key, v); !s) {
        return s;
    }
    for (int i = 0; i < 3; ++i) {
        if (v[i] < lo || v[i] > hi) {
            return error(keyName(key) + "[" + std::to_string(i) + "] = " + fmt(v[i]) +
                         " is outside [" + fmt(lo) + ", " + fmt(hi) + "]");
        }
    }
    out = glm::vec3(v);
    return {};
}

Expected<TomlTable> TomlTable::table(const std::string& key) {
    const toml::node* n = node(key);
    if (!n) {
        return TomlTable(nullptr, keyName(key), mOrigin);
    }
    if (!n->is_table()) {
        return error(keyName(key) + " must be a table, not " + typeName(*n));
    }
    return TomlTable(n->as_table(), keyName(key), mOrigin);
}

Expected<std::vector<TomlTable>> TomlTable::tableArray(const std::string& key) {
    std::vector<TomlTable> out;
    const toml::node* n = node(key);
    if (!n) {
        return out;
    }
    const toml::array* a = n->as_array();
    if (!a) {
        return error(keyName(key) + " must be an array of tables ([[" + keyName(key) + "]])");
    }
    for (size_t i = 0; i < a->size(); ++i) {
        const toml::table* t = a->get(i)->as_table();
        if (!t) {
            return error(keyName(key) + "[" + std::to_string(i) + "] must be a table");
        }
        out.emplace_back(t, keyName(key) + "[" + std::to_string(i) + "]", mOrigin);
    }
    return out;
}

Status TomlTable::checkNoUnknownKeys() const {
    if (!mTable) {
        return {};
    }
    for (const auto& [k, v] : *mTable) {
        std::string key(k.str());
        if (!mSeen.count(key)) {
            return error("unknown key '" + keyName(key) + "'");
        }
    }
    return {};
}

Expected<toml::table> parseToml(const std::string& text, const std::string& origin) {
    try {
        return toml::parse(text, origin);
    } catch (const toml::parse_error& e) {
        std::ostringstream s;
        s << origin << ":" << e.source().begin.line << ":" << e.source().begin.column
          << ": TOML syntax error: " << e.description();
        return makeError(s.str());
    }
}

} // namespace speculum::detail
