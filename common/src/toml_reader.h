#pragma once
// Strict reading of TOML tables for config and scene files: every key read is recorded, so
// leftovers (typos) are reported; wrong types and non-finite numbers are errors naming the
// full dotted key. Private to speculum_common.

#include "speculum/common/expected.h"

#include <glm/glm.hpp>
#include <toml++/toml.h>

#include <cmath>
#include <optional>
#include <set>
#include <string>

namespace speculum::detail {

class TomlTable {
public:
    TomlTable(const toml::table* table, std::string path, std::string origin)
        : mTable(table), mPath(std::move(path)), mOrigin(std::move(origin)) {}

    const std::string& path() const { return mPath; }
    bool present() const { return mTable != nullptr; }
    bool has(const std::string& key) const { return mTable && mTable->contains(key); }
    std::string keyName(const std::string& key) const {
        return mPath.empty() ? key : mPath + "." + key;
    }
    Error error(const std::string& what) const { return makeError(mOrigin + ": " + what); }

    // Each getter leaves `out` unchanged when the key is absent (defaults stay).
    Status getString(const std::string& key, std::string& out);
    Status getBool(const std::string& key, bool& out);
    Status getInt(const std::string& key, int& out, int lo, int hi);
    Status getDouble(const std::string& key, double& out, double lo, double hi);
    Status getFloat(const std::string& key, float& out, float lo, float hi);
    Status getVec3(const std::string& key, glm::dvec3& out);
    Status getVec3(const std::string& key, glm::vec3& out, float lo, float hi);
    // Sub-table (absent -> an empty reader that yields defaults).
    Expected<TomlTable> table(const std::string& key);
    // Array of tables, e.g. [[object]].
    Expected<std::vector<TomlTable>> tableArray(const std::string& key);
    // Error if any key of this table was never read.
    Status checkNoUnknownKeys() const;

private:
    const toml::node* node(const std::string& key);
    const toml::table* mTable;
    std::string mPath;
    std::string mOrigin;
    std::set<std::string> mSeen;
};

// Parses the document; a syntax error reports line and column.
Expected<toml::table> parseToml(const std::string& text, const std::string& origin);

} // namespace speculum::detail
