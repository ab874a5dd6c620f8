#pragma once
// Strict reading of the TOML files Speculum is configured with (wall, scene, simulated rig,
// camera model). A typo must never fall back to a default silently, so the reader reports
// unknown keys, wrong types, non-finite numbers and out-of-range values, each naming the full
// dotted key, as an Error starting with "<who> (<origin>): ".
//
// toml++ stays out of this header (it is a private dependency of speculum_common and needs
// compile flags of its own), so a table is a handle onto the parsed document. Copies of a
// TomlTable share the document and the record of the keys read; not thread-safe.

#include "speculum/common/expected.h"

#include <glm/vec3.hpp>

#include <array>
#include <cstdint>
#include <initializer_list>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

namespace speculum {

enum class TomlNeed { Optional, Required };

// How messages name a key. Plain: `wall.columns = 0 outside 1..16`, `rig.x is missing`. Quoted
// is the camera model file's wording (`'camera.fx' is not finite`, `missing key 'camera.fx'`),
// which its users already match on.
enum class TomlWording { Plain, Quoted };

// A number's allowed interval; an infinite end is unbounded (the value must still be finite).
struct TomlRange {
    double lo;
    double hi;
    bool loOpen = false;
    bool hiOpen = false;

    static TomlRange closed(double lo, double hi) { return {lo, hi, false, false}; }
    // (lo, hi]: for scale factors and widths where lo itself means "no effect" or "nothing".
    static TomlRange aboveTo(double lo, double hi) { return {lo, hi, true, false}; }
    static TomlRange positive();
    static TomlRange any();
};

class TomlTable {
public:
    // Parses a whole document; a syntax error names the line and column. `who` is the
    // Class::method that every message starts with.
    static Expected<TomlTable> parse(const std::string& text, const std::string& who,
                                     const std::string& origin,
                                     TomlWording wording = TomlWording::Plain);

    // A sub-table that is absent reads as present() == false: every optional getter leaves its
    // default, every required one fails.
    bool present() const;
    bool has(std::string_view key) const;
    // The key holds a table: for keys that take either a short string or a table.
    bool isTable(std::string_view key) const;
    // The full dotted name as messages spell it ("screen.planar.width", "projector[2].id").
    std::string keyName(std::string_view key) const;
    // An error with this document's "<who> (<origin>): " prefix.
    Error error(const std::string& what) const;

    // Getters: an absent optional key leaves `out` unchanged; a key that is present but wrong
    // leaves `out` unchanged and returns the error. Floating-point reads accept TOML integers;
    // integer reads reject 3.0 (a float where an integer belongs is more likely a mistake).
    Status getString(std::string_view key, std::string& out, TomlNeed need = TomlNeed::Optional);
    Status getNonEmptyString(std::string_view key, std::string& out,
                             TomlNeed need = TomlNeed::Optional);
    Status getBool(std::string_view key, bool& out, TomlNeed need = TomlNeed::Optional);
    Status getInt(std::string_view key, int& out, int lo, int hi,
                  TomlNeed need = TomlNeed::Optional);
    Status getInt64(std::string_view key, std::int64_t& out, std::int64_t lo, std::int64_t hi,
                    TomlNeed need = TomlNeed::Optional);
    Status getNumber(std::string_view key, double& out, TomlRange range,
                     TomlNeed need = TomlNeed::Optional);
    Status getNumber(std::string_view key, float& out, TomlRange range,
                     TomlNeed need = TomlNeed::Optional);
    // Exactly 3 finite numbers, each within `range`.
    Status getVec3(std::string_view key, glm::dvec3& out, TomlRange range = TomlRange::any(),
                   TomlNeed need = TomlNeed::Optional);
    Status getVec3(std::string_view key, glm::vec3& out, TomlRange range,
                   TomlNeed need = TomlNeed::Optional);
    // A 3x3 matrix written as 3 rows of 3 finite numbers.
    Status getRows3(std::string_view key, std::array<glm::dvec3, 3>& rows,
                    TomlNeed need = TomlNeed::Optional);

    Expected<TomlTable> table(std::string_view key, TomlNeed need = TomlNeed::Optional);
    // [[key]] entries, named key[0], key[1], ...; absent is an empty list.
    Expected<std::vector<TomlTable>> tableArray(std::string_view key);

    // Unknown keys, checked before reading: use it where a later error (a required key) would
    // otherwise hide the typo that caused it.
    Status allowOnly(std::initializer_list<std::string_view> keys) const;
    // Unknown keys, checked after reading: every key that no getter asked for.
    Status checkNoUnknownKeys() const;

private:
    struct Document;
    struct Impl;
    explicit TomlTable(std::shared_ptr<Impl> impl);
    std::shared_ptr<Impl> mImpl;
};

// Shortest text that reads back to the same double ("nan", "inf", "-inf" for the rest), so a
// message shows the value as the file wrote it (std::format is not in g++ 12).
std::string formatShortest(double v);

} // namespace speculum
