// Wall configuration: defaults, TOML parsing with strict validation, canonical TOML output.
//
// TOML schema (deploy/config/paper-dome.toml is the shipped default, deploy/config/paper-wall.toml
// the planar variant; both document every key). Every key is optional and defaults to
// defaultWall() (the dome; for screen.type = "planar", wall.name and viewer.eye default to
// planarWall()'s); unknown keys are errors so that a typo ("colums") can never silently fall
// back to a default.
//
//   [wall]
//   name        = "paper-3x2-planar"  # string, non-empty
//   columns     = 3                   # integer 1..16
//   rows        = 2                   # integer 1..16
//   tile_width  = 1024                # integer 1..16384, pixels per projector
//   tile_height = 768                 # integer 1..16384
//   overlap_x   = 102                 # integer, 0 <= overlap_x < tile_width
//   overlap_y   = 76                  # integer, 0 <= overlap_y < tile_height
//
//   [screen]
//   type = "dome"                     # "planar" | "dome"
//
//   [screen.planar]                   # rig space, metres
//   center = [0.0, 0.0, 0.0]          # 3 finite numbers
//   normal = [0.0, 0.0, 1.0]          # towards the viewer; non-zero, not parallel to up
//   up     = [0.0, 1.0, 0.0]          # projected onto the plane
//   width  = 2.868                    # > 0, across all columns
//   height = 1.46                     # > 0, must equal width * totalHeight / totalWidth
//                                     # (square pixels) within 1e-3 relative
//
//   [screen.dome]
//   center  = [0.0, 0.0, 0.0]
//   radius  = 2.0                     # > 0
//   zenith  = [0.0, 1.0, 0.0]         # non-zero, not parallel to forward
//   forward = [0.0, 0.0, -1.0]
//
//   [viewer]
//   eye  = [0.0, 0.1, 0.0]            # dome default; planar default [0, 0, 2.5], strictly in
//                                     # front of the screen (along normal)
//   near = 0.05                       # > 0
//   far  = 500.0                      # > near
//
//   [cluster]
//   listen_address   = "127.0.0.1"    # string, non-empty
//   port             = 7600           # integer 0..65535
//   secret_file      = "cluster.secret" # relative to the wall file
//   join_timeout_ms  = 30000          # integer > 0
//   frame_timeout_ms = 60000          # integer > 0
//
//   [[projector]]                     # optional; default: one per tile on 127.0.0.1.
//   id          = 0                   # required in an entry; ids cover 0..n-1 exactly once,
//                                     # id = row * columns + column, row 0 at the top
//   host        = "127.0.0.1"         # optional
//   calibration = ""                  # optional, relative to the wall file; "" = nominal
//
// Integers are TOML integers (1024.0 is a type error); floating-point keys also accept TOML
// integers. nan and inf are TOML literals, so finiteness is checked explicitly.

#include "speculum/common/wall.h"

#include "speculum/common/check.h"

#include <toml++/toml.h>

#include <glm/geometric.hpp>

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <fstream>
#include <initializer_list>
#include <limits>
#include <sstream>
#include <stdexcept>
#include <string_view>

namespace speculum {

namespace {

constexpr int kMaxGridSize = 16;
constexpr int kMaxTileSize = 16384;
// Square-pixel tolerance on the planar height: loose enough for hand-typed millimetre values
// (2.868 m / 2868 px), tight enough that a visibly stretched image (0.1% = 3 px over the wall
// width) is rejected.
constexpr double kAspectTolerance = 1e-3;
// Vectors shorter than this are a typo (e.g. [0, 0, 0]); normalising them would only amplify
// rounding noise.
constexpr double kMinVectorLength = 1e-9;
// |cross| of two unit vectors below this means they are parallel within ~1e-6 rad: no usable
// right axis can be derived from them.
constexpr double kMinCrossLength = 1e-6;
// The eye must be measurably in front of the plane; 1 micrometre is far below any physical
// viewing distance and far above double rounding of rig coordinates.
constexpr double kMinEyeDistance = 1e-6;
// The paper's dome (the default wall): the viewer a little above the dome's centre, where the
// projectors below the centre do not block the view.
constexpr const char* kDomeName = "paper-3x2-dome";
constexpr glm::dvec3 kDomeEye{0.0, 0.1, 0.0};

// Shortest text that reads back to the same double (std::format is not in g++ 12).
std::string formatDouble(double v) {
    if (std::isnan(v)) {
        return "nan";
    }
    if (std::isinf(v)) {
        return v > 0 ? "inf" : "-inf";
    }
    char buf[64];
    auto res = std::to_chars(buf, buf + sizeof(buf), v);
    std::string s(buf, res.ptr);
    // A bare "2" would read back as a TOML integer; keep floats floats in canonical output.
    if (s.find_first_of(".eE") == std::string::npos) {
        s += ".0";
    }
    return s;
}

std::string formatVec(const glm::dvec3& v) {
    return "[" + formatDouble(v.x) + ", " + formatDouble(v.y) + ", " + formatDouble(v.z) + "]";
}

// TOML basic string with the escapes the spec requires.
std::string quoteToml(std::string_view s) {
    std::string out = "\"";
    for (char c : s) {
        auto uc = static_cast<unsigned char>(c);
        switch (c) {
        case '"':
            out += "\\\"";
            break;
        case '\\':
            out += "\\\\";
            break;
        case '\n':
            out += "\\n";
            break;
        case '\t':
            out += "\\t";
            break;
        case '\r':
            out += "\\r";
            break;
        default:
            if (uc < 0x20 || uc == 0x7f) {
                char esc[8];
                std::snprintf(esc, sizeof(esc), "\\u%04X", uc);
                out += esc;
            } else {
                out += c;
            }
        }
    }
    out += "\"";
    return out;
}

std::vector<ProjectorConfig> defaultProjectors(int columns, int rows) {
    std::vector<ProjectorConfig> projectors;
    for (int id = 0; id < columns * rows; ++id) {
        ProjectorConfig p;
        p.id = id;
        p.column = id % columns;
        p.row = id / columns;
        projectors.push_back(p);
    }
    return projectors;
}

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

// Thrown inside the parser only; parseWallConfig turns it into an Error.
class ConfigError : public std::runtime_error {
public:
    using std::runtime_error::runtime_error;
};

class WallParser {
public:
    explicit WallParser(std::string origin) : mOrigin(std::move(origin)) {}

    [[noreturn]] void fail(const std::string& message) const {
        throw ConfigError("WallConfig::parse (" + mOrigin + "): " + message);
    }

    WallConfig parse(const toml::table& root) {
        WallConfig wall = defaultWall();
        wall.projectors.clear();
        bool nameGiven = false;
        bool eyeGiven = false;

        checkKeys(root, "", {"wall", "screen", "viewer", "cluster", "projector"});

        if (const toml::table* t = subTable(root, "wall", "wall")) {
            checkKeys(
                *t, "wall",
                {"name", "columns", "rows", "tile_width", "tile_height", "overlap_x", "overlap_y"});
            nameGiven = t->contains("name");
            readString(*t, "wall", "name", wall.name, false);
            readInt(*t, "wall", "columns", wall.columns, 1, kMaxGridSize);
            readInt(*t, "wall", "rows", wall.rows, 1, kMaxGridSize);
            readInt(*t, "wall", "tile_width", wall.tileWidth, 1, kMaxTileSize);
            readInt(*t, "wall", "tile_height", wall.tileHeight, 1, kMaxTileSize);
            readInt(*t, "wall", "overlap_x", wall.overlapX, 0, kMaxTileSize);
            readInt(*t, "wall", "overlap_y", wall.overlapY, 0, kMaxTileSize);
        }
        if (wall.overlapX >= wall.tileWidth) {
            fail("wall.overlap_x = " + std::to_string(wall.overlapX) +
                 " must be smaller than wall.tile_width (" + std::to_string(wall.tileWidth) + ")");
        }
        if (wall.overlapY >= wall.tileHeight) {
            fail("wall.overlap_y = " + std::to_string(wall.overlapY) +
                 " must be smaller than wall.tile_height (" + std::to_string(wall.tileHeight) +
                 ")");
        }

        if (const toml::table* t = subTable(root, "screen", "screen")) {
            checkKeys(*t, "screen", {"type", "planar", "dome"});
            std::string type = "planar";
            readString(*t, "screen", "type", type, false);
            if (type == "planar") {
                wall.screenType = ScreenType::Planar;
            } else if (type == "dome") {
                wall.screenType = ScreenType::Dome;
            } else {
                fail("screen.type = " + quoteToml(type) + " must be \"planar\" or \"dome\"");
            }
            if (const toml::table* p = subTable(*t, "planar", "screen.planar")) {
                const std::string pre = "screen.planar";
                checkKeys(*p, pre, {"center", "normal", "up", "width", "height"});
                readVec3(*p, pre, "center", wall.planar.center);
                readVec3(*p, pre, "normal", wall.planar.normal);
                readVec3(*p, pre, "up", wall.planar.up);
                readPositive(*p, pre, "width", wall.planar.width);
                readPositive(*p, pre, "height", wall.planar.height);
            }
            if (const toml::table* d = subTable(*t, "dome", "screen.dome")) {
                const std::string pre = "screen.dome";
                checkKeys(*d, pre, {"center", "radius", "zenith", "forward"});
                readVec3(*d, pre, "center", wall.dome.center);
                readPositive(*d, pre, "radius", wall.dome.radius);
                readVec3(*d, pre, "zenith", wall.dome.zenith);
                readVec3(*d, pre, "forward", wall.dome.forward);
            }
        }
        checkFrame(wall.planar.normal, "screen.planar.normal", wall.planar.up, "screen.planar.up");
        checkFrame(wall.dome.zenith, "screen.dome.zenith", wall.dome.forward,
                   "screen.dome.forward");

        if (const toml::table* t = subTable(root, "viewer", "viewer")) {
            checkKeys(*t, "viewer", {"eye", "near", "far"});
            eyeGiven = t->contains("eye");
            readVec3(*t, "viewer", "eye", wall.eye);
            readPositive(*t, "viewer", "near", wall.nearPlane);
            readPositive(*t, "viewer", "far", wall.farPlane);
        }
        // The defaults follow the screen type: the dome's eye sits near its centre, which is
        // behind a planar screen through the same origin.
        if (wall.screenType == ScreenType::Planar) {
            const WallConfig planar = planarWall();
            wall.name = nameGiven ? wall.name : planar.name;
            wall.eye = eyeGiven ? wall.eye : planar.eye;
        }
        if (!(wall.farPlane > wall.nearPlane)) {
            fail("viewer.far = " + formatDouble(wall.farPlane) +
                 " must be greater than viewer.near (" + formatDouble(wall.nearPlane) + ")");
        }

        // Cross-checks that only matter for the screen actually in use: a dome config need not
        // keep the (unused) planar section consistent with its pixel grid.
        if (wall.screenType == ScreenType::Planar) {
            checkPlanarAspect(wall);
            glm::dvec3 n = glm::normalize(wall.planar.normal);
            double distance = glm::dot(wall.eye - wall.planar.center, n);
            if (!(distance > kMinEyeDistance)) {
                fail("viewer.eye = " + formatVec(wall.eye) +
                     " must be in front of the planar screen (signed distance along "
                     "screen.planar.normal is " +
                     formatDouble(distance) + " m, must be > 1e-6 m)");
            }
        }

        if (const toml::table* t = subTable(root, "cluster", "cluster")) {
            const std::string pre = "cluster";
            checkKeys(
                *t, pre,
                {"listen_address", "port", "secret_file", "join_timeout_ms", "frame_timeout_ms"});
            readString(*t, pre, "listen_address", wall.cluster.listenAddress, false);
            readInt(*t, pre, "port", wall.cluster.port, 0, 65535);
            std::string secret = wall.cluster.secretFile.string();
            readString(*t, pre, "secret_file", secret, false);
            wall.cluster.secretFile = secret;
            readInt(*t, pre, "join_timeout_ms", wall.cluster.joinTimeoutMs, 1,
                    std::numeric_limits<int>::max());
            readInt(*t, pre, "frame_timeout_ms", wall.cluster.frameTimeoutMs, 1,
                    std::numeric_limits<int>::max());
        }

        wall.projectors = parseProjectors(root, wall);
        return wall;
    }

private:
    static std::string join(const std::string& prefix, std::string_view key) {
        return prefix.empty() ? std::string(key) : prefix + "." + std::string(key);
    }

    void checkKeys(const toml::table& t, const std::string& prefix,
                   std::initializer_list<std::string_view> allowed) const {
        for (auto&& [key, node] : t) {
            (void)node;
            if (std::find(allowed.begin(), allowed.end(), key.str()) == allowed.end()) {
                fail("unknown key '" + join(prefix, key.str()) + "'");
            }
        }
    }

    // nullptr when absent; an error when present but not a table.
    const toml::table* subTable(const toml::table& t, std::string_view key,
                                const std::string& fullKey) const {
        const toml::node* node = t.get(key);
        if (!node) {
            return nullptr;
        }
        if (!node->is_table()) {
            fail(fullKey + " must be a table, got " + typeName(*node));
        }
        return node->as_table();
    }

    void readInt(const toml::table& t, const std::string& prefix, std::string_view key, int& out,
                 long long minValue, long long maxValue) const {
        const toml::node* node = t.get(key);
        if (!node) {
            return;
        }
        const std::string name = join(prefix, key);
        if (!node->is_integer()) {
            fail(name + " must be an integer, got " + typeName(*node));
        }
        std::int64_t v = node->as_integer()->get();
        if (v < minValue || v > maxValue) {
            fail(name + " = " + std::to_string(v) + " must be in " + std::to_string(minValue) +
                 ".." + std::to_string(maxValue));
        }
        out = static_cast<int>(v);
    }

    double numberValue(const toml::node& node, const std::string& name) const {
        double v = 0.0;
        if (node.is_floating_point()) {
            v = node.as_floating_point()->get();
        } else if (node.is_integer()) {
            v = static_cast<double>(node.as_integer()->get());
        } else {
            fail(name + " must be a number, got " + typeName(node));
        }
        if (!std::isfinite(v)) {
            fail(name + " = " + formatDouble(v) + " must be finite");
        }
        return v;
    }

    void readPositive(const toml::table& t, const std::string& prefix, std::string_view key,
                      double& out) const {
        const toml::node* node = t.get(key);
        if (!node) {
            return;
        }
        const std::string name = join(prefix, key);
        double v = numberValue(*node, name);
        if (!(v > 0.0)) {
            fail(name + " = " + formatDouble(v) + " must be greater than 0");
        }
        out = v;
    }

    void readVec3(const toml::table& t, const std::string& prefix, std::string_view key,
                  glm::dvec3& out) const {
        const toml::node* node = t.get(key);
        if (!node) {
            return;
        }
        const std::string name = join(prefix, key);
        const toml::array* arr = node->as_array();
        if (!arr || arr->size() != 3) {
            fail(name + " must be an array of exactly 3 numbers, got " +
                 (arr ? "an array of " + std::to_string(arr->size()) : typeName(*node)));
        }
        glm::dvec3 v;
        for (int i = 0; i < 3; ++i) {
            v[i] = numberValue(*arr->get(static_cast<size_t>(i)),
                               name + "[" + std::to_string(i) + "]");
        }
        out = v;
    }

    void readString(const toml::table& t, const std::string& prefix, std::string_view key,
                    std::string& out, bool allowEmpty) const {
        const toml::node* node = t.get(key);
        if (!node) {
            return;
        }
        const std::string name = join(prefix, key);
        if (!node->is_string()) {
            fail(name + " must be a string, got " + typeName(*node));
        }
        std::string v = node->as_string()->get();
        if (!allowEmpty && v.empty()) {
            fail(name + " must not be empty");
        }
        out = std::move(v);
    }

    void checkFrame(const glm::dvec3& a, const std::string& aName, const glm::dvec3& b,
                    const std::string& bName) const {
        if (!(glm::length(a) > kMinVectorLength)) {
            fail(aName + " = " + formatVec(a) + " must be non-zero");
        }
        if (!(glm::length(b) > kMinVectorLength)) {
            fail(bName + " = " + formatVec(b) + " must be non-zero");
        }
        double c = glm::length(glm::cross(glm::normalize(a), glm::normalize(b)));
        if (!(c > kMinCrossLength)) {
            fail(aName + " = " + formatVec(a) + " and " + bName + " = " + formatVec(b) +
                 " must not be parallel");
        }
    }

    void checkPlanarAspect(const WallConfig& wall) const {
        const double tw = wall.totalWidth();
        const double th = wall.totalHeight();
        const double ratio = (wall.planar.width / tw) / (wall.planar.height / th);
        if (!(std::abs(ratio - 1.0) <= kAspectTolerance)) {
            const double expected = th * wall.planar.width / tw;
            fail("screen.planar.height = " + formatDouble(wall.planar.height) +
                 " does not give square pixels: expected " + formatDouble(expected) +
                 " (= screen.planar.width " + formatDouble(wall.planar.width) + " * " +
                 std::to_string(wall.totalHeight()) + " / " + std::to_string(wall.totalWidth()) +
                 " wall pixels) within a relative 1e-3");
        }
    }

    std::vector<ProjectorConfig> parseProjectors(const toml::table& root,
                                                 const WallConfig& wall) const {
        const toml::node* node = root.get("projector");
        if (!node) {
            return defaultProjectors(wall.columns, wall.rows);
        }
        const toml::array* arr = node->as_array();
        if (!arr) {
            fail(std::string("projector must be an array of tables ([[projector]]), got ") +
                 typeName(*node));
        }
        const int n = wall.nodeCount();
        std::vector<ProjectorConfig> projectors;
        std::vector<bool> seen(static_cast<size_t>(n), false);
        for (size_t i = 0; i < arr->size(); ++i) {
            const std::string pre = "projector[" + std::to_string(i) + "]";
            const toml::node& entry = *arr->get(i);
            if (!entry.is_table()) {
                fail(pre + " must be a table, got " + typeName(entry));
            }
            const toml::table& t = *entry.as_table();
            checkKeys(t, pre, {"id", "host", "calibration"});
            if (!t.get("id")) {
                fail(pre + ".id is required");
            }
            ProjectorConfig p;
            readInt(t, pre, "id", p.id, 0, n - 1);
            if (seen[static_cast<size_t>(p.id)]) {
                fail(pre + ".id = " + std::to_string(p.id) + " is a duplicate projector id");
            }
            seen[static_cast<size_t>(p.id)] = true;
            readString(t, pre, "host", p.host, false);
            readString(t, pre, "calibration", p.calibration, true);
            p.column = p.id % wall.columns;
            p.row = p.id / wall.columns;
            projectors.push_back(std::move(p));
        }
        for (int id = 0; id < n; ++id) {
            if (!seen[static_cast<size_t>(id)]) {
                fail("projector: no entry with id = " + std::to_string(id) +
                     " (ids must cover 0.." + std::to_string(n - 1) + " exactly once)");
            }
        }
        std::sort(projectors.begin(), projectors.end(),
                  [](const ProjectorConfig& a, const ProjectorConfig& b) { return a.id < b.id; });
        return projectors;
    }

    std::string mOrigin;
};

} // namespace

PixelRect WallConfig::tileRect(int id) const {
    SPECULUM_CHECK(id >= 0 && id < nodeCount())
        << "WallConfig::tileRect: tile id " << id << " out of range 0.." << nodeCount() - 1;
    const int column = id % columns;
    const int row = id / columns;
    return PixelRect{column * (tileWidth - overlapX), row * (tileHeight - overlapY), tileWidth,
                     tileHeight};
}

WallConfig WallConfig::scaledDown(int divisor) const {
    SPECULUM_CHECK(divisor >= 1) << "WallConfig::scaledDown: divisor " << divisor
                                 << " must be >= 1";
    // Round half up, so 102/4 = 25.5 becomes 26 (a 3x2 paper wall /4 is 716x365 pixels).
    auto scale = [divisor](int v) { return (v + divisor / 2) / divisor; };
    WallConfig w = *this;
    w.tileWidth = std::max(1, scale(tileWidth));
    w.tileHeight = std::max(1, scale(tileHeight));
    w.overlapX = std::min(scale(overlapX), w.tileWidth - 1);
    w.overlapY = std::min(scale(overlapY), w.tileHeight - 1);
    // Screen size and eye stay physical. Where rounding changes the pixel grid's aspect, the
    // height follows the width so pixels stay square (the frustum maps metres per pixel from
    // screen size / total pixels); an unchanged aspect keeps the height bit-exact.
    const long long oldAspect = static_cast<long long>(totalWidth()) * w.totalHeight();
    const long long newAspect = static_cast<long long>(w.totalWidth()) * totalHeight();
    if (oldAspect != newAspect) {
        w.planar.height = w.totalHeight() * (planar.width / w.totalWidth());
    }
    return w;
}

std::filesystem::path WallConfig::resolve(const std::filesystem::path& p) const {
    if (p.is_absolute()) {
        return p;
    }
    const std::filesystem::path base = sourceFile.empty()
                                           ? std::filesystem::current_path()
                                           : std::filesystem::absolute(sourceFile).parent_path();
    return (base / p).lexically_normal();
}

WallConfig planarWall() {
    WallConfig wall; // the struct defaults are the paper's grid on a planar screen
    wall.projectors = defaultProjectors(wall.columns, wall.rows);
    return wall;
}

WallConfig defaultWall() {
    WallConfig wall = planarWall();
    wall.name = kDomeName;
    wall.screenType = ScreenType::Dome;
    wall.eye = kDomeEye;
    return wall;
}

Expected<WallConfig> parseWallConfig(const std::string& tomlText, const std::string& origin) {
    toml::table root;
#if TOML_EXCEPTIONS
    try {
        root = toml::parse(tomlText, origin);
    } catch (const toml::parse_error& e) {
        std::ostringstream msg;
        msg << "WallConfig::parse (" << origin << "): TOML syntax error at line "
            << e.source().begin.line << ", column " << e.source().begin.column << ": "
            << e.description();
        return makeError(msg.str());
    }
#else
    toml::parse_result result = toml::parse(tomlText, origin);
    if (!result) {
        const toml::parse_error& e = result.error();
        std::ostringstream msg;
        msg << "WallConfig::parse (" << origin << "): TOML syntax error at line "
            << e.source().begin.line << ", column " << e.source().begin.column << ": "
            << e.description();
        return makeError(msg.str());
    }
    root = std::move(result).table();
#endif
    try {
        return WallParser(origin).parse(root);
    } catch (const ConfigError& e) {
        return makeError(e.what());
    }
}

Expected<WallConfig> loadWallConfig(const std::filesystem::path& file) {
    std::ifstream in(file, std::ios::binary);
    if (!in) {
        return makeError("loadWallConfig: cannot open wall config file '" + file.string() + "'");
    }
    std::ostringstream text;
    text << in.rdbuf();
    if (in.bad()) {
        return makeError("loadWallConfig: cannot read wall config file '" + file.string() + "'");
    }
    Expected<WallConfig> wall = parseWallConfig(text.str(), file.string());
    if (wall) {
        wall->sourceFile = file;
    }
    return wall;
}

std::string wallConfigToToml(const WallConfig& wall) {
    std::ostringstream out;
    out << "# Speculum wall configuration (canonical form, see deploy/config/paper-wall.toml)\n\n";
    out << "[wall]\n";
    out << "name = " << quoteToml(wall.name) << "\n";
    out << "columns = " << wall.columns << "\n";
    out << "rows = " << wall.rows << "\n";
    out << "tile_width = " << wall.tileWidth << "\n";
    out << "tile_height = " << wall.tileHeight << "\n";
    out << "overlap_x = " << wall.overlapX << "\n";
    out << "overlap_y = " << wall.overlapY << "\n\n";

    out << "[screen]\n";
    out << "type = " << (wall.screenType == ScreenType::Dome ? "\"dome\"" : "\"planar\"") << "\n\n";
    out << "[screen.planar]\n";
    out << "center = " << formatVec(wall.planar.center) << "\n";
    out << "normal = " << formatVec(wall.planar.normal) << "\n";
    out << "up = " << formatVec(wall.planar.up) << "\n";
    out << "width = " << formatDouble(wall.planar.width) << "\n";
    out << "height = " << formatDouble(wall.planar.height) << "\n\n";
    out << "[screen.dome]\n";
    out << "center = " << formatVec(wall.dome.center) << "\n";
    out << "radius = " << formatDouble(wall.dome.radius) << "\n";
    out << "zenith = " << formatVec(wall.dome.zenith) << "\n";
    out << "forward = " << formatVec(wall.dome.forward) << "\n\n";

    out << "[viewer]\n";
    out << "eye = " << formatVec(wall.eye) << "\n";
    out << "near = " << formatDouble(wall.nearPlane) << "\n";
    out << "far = " << formatDouble(wall.farPlane) << "\n\n";

    out << "[cluster]\n";
    out << "listen_address = " << quoteToml(wall.cluster.listenAddress) << "\n";
    out << "port = " << wall.cluster.port << "\n";
    out << "secret_file = " << quoteToml(wall.cluster.secretFile.string()) << "\n";
    out << "join_timeout_ms = " << wall.cluster.joinTimeoutMs << "\n";
    out << "frame_timeout_ms = " << wall.cluster.frameTimeoutMs << "\n";

    for (const ProjectorConfig& p : wall.projectors) {
        out << "\n[[projector]]\n";
        out << "id = " << p.id << "\n";
        out << "host = " << quoteToml(p.host) << "\n";
        out << "calibration = " << quoteToml(p.calibration) << "\n";
    }
    return out.str();
}

} // namespace speculum
