// The document as JSON. See pelt/document_json.hpp for the contract and docs/file-format.md for
// the format itself.
#include "pelt/document_json.hpp"
#include "pelt/parameters.hpp"

#include "pelt/atomic_file.hpp"

#include <fcntl.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstring>
#include <fstream>
#include <functional>
#include <limits>
#include <utility>
#include <variant>
#include <vector>

#include "pelt/error.hpp"

namespace fs = std::filesystem;

namespace pelt {
namespace {

using json = nlohmann::json;
using ojson = nlohmann::ordered_json;

constexpr double kMaxExactInteger = 9007199254740992.0;  // 2^53

// ---------------------------------------------------------------------------------------------
// Numbers and names in messages

std::string fmt(double v);

std::string fmt(float v) {
    if (std::isnan(v)) return "nan";
    if (std::isinf(v)) return v > 0 ? "inf" : "-inf";
    if (v == std::floor(v) && std::fabs(v) < 1e15f) return fmt(double(v));
    char buf[32];
    const auto r = std::to_chars(buf, buf + sizeof buf, v);
    return std::string(buf, r.ptr);
}

std::string fmt(double v) {
    if (std::isnan(v)) return "nan";
    if (std::isinf(v)) return v > 0 ? "inf" : "-inf";
    char buf[32];
    if (v == std::floor(v) && std::fabs(v) < 1e15) {  // whole numbers in full: 100000, not 1e+05
        const auto r = std::to_chars(buf, buf + sizeof buf, static_cast<long long>(v));
        return std::string(buf, r.ptr);
    }
    const auto r = std::to_chars(buf, buf + sizeof buf, v);
    return std::string(buf, r.ptr);
}

// The double whose shortest decimal form is the float's shortest decimal form, so that 0.7f is
// written as 0.7 (not 0.699999988079071) and still reads back as exactly 0.7f.
double tidy(float f) {
    if (!std::isfinite(f)) return double(f);
    char buf[32];
    const auto r = std::to_chars(buf, buf + sizeof buf, f);
    double d = 0;
    std::from_chars(buf, r.ptr, d);
    return float(d) == f ? d : double(f);
}

std::string dump_safe(const json& v) { return v.dump(-1, ' ', false, json::error_handler_t::replace); }

// A short description of a JSON value for "got ..." in messages.
std::string describe(const json& v) {
    switch (v.type()) {
        case json::value_t::null: return "null";
        case json::value_t::boolean: return v.get<bool>() ? "true" : "false";
        case json::value_t::number_float: return fmt(v.get<double>());
        case json::value_t::number_integer:
        case json::value_t::number_unsigned: return dump_safe(v);
        case json::value_t::string: {
            std::string s = dump_safe(v);
            if (s.size() > 60) s = s.substr(0, 56) + "...\"";
            return "the string " + s;
        }
        case json::value_t::array:
            return v.empty() ? "an empty array" : "an array of " + std::to_string(v.size());
        case json::value_t::object: return v.empty() ? "an empty object" : "an object";
        default: return "a value of type " + std::string(v.type_name());
    }
}

bool plain_key(const std::string& k) {
    if (k.empty()) return false;
    for (char c : k)
        if (!(std::isalnum(static_cast<unsigned char>(c)) || c == '_' || c == '-')) return false;
    return true;
}

std::string child(const std::string& path, const std::string& key) {
    if (!plain_key(key)) return path + "[" + dump_safe(json(key)) + "]";
    return path.empty() ? key : path + "." + key;
}

std::string child(const std::string& path, std::size_t i) { return path + "[" + std::to_string(i) + "]"; }

// Keys a build that does not know them keeps without complaint in objects of fixed shape.
bool is_extension(const std::string& k) { return k.size() > 2 && k[0] == 'x' && (k[1] == '_' || k[1] == '-'); }

std::size_t edit_distance(const std::string& a, const std::string& b) {
    std::vector<std::size_t> prev(b.size() + 1), cur(b.size() + 1);
    for (std::size_t j = 0; j <= b.size(); ++j) prev[j] = j;
    for (std::size_t i = 1; i <= a.size(); ++i) {
        cur[0] = i;
        for (std::size_t j = 1; j <= b.size(); ++j) {
            const bool same = std::tolower(static_cast<unsigned char>(a[i - 1])) ==
                              std::tolower(static_cast<unsigned char>(b[j - 1]));
            cur[j] = std::min({prev[j] + 1, cur[j - 1] + 1, prev[j - 1] + (same ? 0 : 1)});
        }
        std::swap(prev, cur);
    }
    return prev[b.size()];
}

// Depth of nested arrays and objects in `v` (0 for a scalar), without recursion; stops counting
// once it exceeds `limit`.
std::size_t nesting_depth(const json& v, std::size_t limit) {
    std::size_t deepest = 0;
    std::vector<std::pair<const json*, std::size_t>> stack{{&v, 1}};
    while (!stack.empty()) {
        const auto [p, d] = stack.back();
        stack.pop_back();
        if (!p->is_structured()) continue;
        deepest = std::max(deepest, d);
        if (deepest > limit) return deepest;
        for (const json& e : *p) stack.emplace_back(&e, d + 1);
    }
    return deepest;
}

const std::array<const char*, 3> kShadingModels = {"kajiya-kay", "marschner", "chiang"};

bool known_model(const std::string& m) {
    return std::find_if(kShadingModels.begin(), kShadingModels.end(), [&](const char* k) { return m == k; }) !=
           kShadingModels.end();
}

std::string model_list() {
    std::string s;
    for (std::size_t i = 0; i < kShadingModels.size(); ++i) s += (i ? ", " : "") + std::string(kShadingModels[i]);
    return s;
}

template <class E>
using EnumNames = std::vector<std::pair<const char*, E>>;

const EnumNames<Tool> kTools = {{"grow", Tool::Grow}, {"comb", Tool::Comb}, {"erase", Tool::Erase}};
const EnumNames<LayerMode> kLayerModes = {{"fill", LayerMode::Fill}, {"strokes", LayerMode::Strokes}};
const EnumNames<StrokeDirection> kStrokeDirections = {{"stroke", StrokeDirection::Stroke}, {"photo", StrokeDirection::Photo}};
const EnumNames<LayerDirection> kLayerDirections = {{"gravity", LayerDirection::Gravity}, {"photo", LayerDirection::Photo}};
const EnumNames<PressureMapping> kPressures = {{"none", PressureMapping::None},
                                               {"density", PressureMapping::Density},
                                               {"length", PressureMapping::Length},
                                               {"both", PressureMapping::Both}};
const EnumNames<LightMode> kLightModes = {{"auto", LightMode::Auto}, {"manual", LightMode::Manual}, {"both", LightMode::Both}};
const EnumNames<Scattering> kScatterings = {{"single", Scattering::Single}, {"dual", Scattering::Dual}, {"path", Scattering::Path}};
const EnumNames<HighlightMethod> kHighlightMethods = {{"local", HighlightMethod::Local}, {"colour", HighlightMethod::Colour}};

template <class E>
std::string enum_list(const EnumNames<E>& names) {
    std::string s;
    for (std::size_t i = 0; i < names.size(); ++i) s += (i ? ", " : "") + std::string(names[i].first);
    return s;
}

template <class E>
bool enum_valid(E e, const EnumNames<E>& names) {
    return std::any_of(names.begin(), names.end(), [&](const auto& n) { return n.second == e; });
}

struct Version {
    int major = 0, minor = 0;
};

// "MAJOR.MINOR", both decimal numbers without sign.
bool parse_version(const std::string& s, Version& v) {
    const std::size_t dot = s.find('.');
    if (dot == std::string::npos || dot == 0 || dot + 1 == s.size() || dot > 9 || s.size() - dot - 1 > 9) return false;
    for (std::size_t i = 0; i < s.size(); ++i)
        if (i != dot && !std::isdigit(static_cast<unsigned char>(s[i]))) return false;
    std::from_chars(s.data(), s.data() + dot, v.major);
    std::from_chars(s.data() + dot + 1, s.data() + s.size(), v.minor);
    return true;
}

// ---------------------------------------------------------------------------------------------
// Reading

struct Ctx {
    const std::string& source;
    const DocumentLimits& limits;
    bool newer_minor = false;
    bool legacy_hair = false;  // a file older than 1.2: its hair defaults are the old ones
    bool consume = false;  // the JSON is the caller's to spend (parse_document of an rvalue)
    PackedPoints* side = nullptr;  // points packed beside the JSON while parsing

    [[noreturn]] void fail(const std::string& path, const std::string& why) const {
        throw InputError(source, (path.empty() ? std::string("top level") : path) + ": " + why);
    }
};

// Where the unknown fields of an object go: a path below the `extra` of the nearest enclosing
// Document, Layer or Stroke. Created only when something is kept.
struct Sink {
    json* root = nullptr;
    std::vector<std::variant<std::string, std::size_t>> rel;

    Sink key(const std::string& k) const {
        Sink s = *this;
        s.rel.emplace_back(k);
        return s;
    }
    Sink index(std::size_t i) const {
        Sink s = *this;
        s.rel.emplace_back(i);
        return s;
    }
    json& get() const {
        json* j = root;
        if (!j->is_object()) *j = json::object();
        for (const auto& seg : rel) {
            if (const auto* k = std::get_if<std::string>(&seg)) {
                if (!j->is_object()) *j = json::object();
                j = &(*j)[*k];
            } else {
                const std::size_t i = std::get<std::size_t>(seg);
                if (!j->is_array()) *j = json::array();
                while (j->size() <= i) j->push_back(nullptr);
                j = &(*j)[i];
            }
        }
        if (!j->is_object()) *j = json::object();
        return *j;
    }
};

// One JSON object being read: hands out its known fields and, at the end, keeps or refuses the
// rest. `open` objects (those with an `extra`) keep every unknown field.
class Obj {
public:
    Obj(const Ctx& c, const json& j, std::string path, Sink sink, bool open)
        : c_(c), j_(j), path_(std::move(path)), sink_(std::move(sink)), open_(open) {
        if (!j_.is_object()) c_.fail(path_, "must be an object (got " + describe(j_) + ")");
    }

    const Ctx& ctx() const { return c_; }
    const std::string& path() const { return path_; }
    std::string at(const char* key) const { return child(path_, key); }
    const Sink& sink() const { return sink_; }

    const json* get(const char* key) {
        known_.emplace_back(key);
        const auto it = j_.find(key);
        return it == j_.end() ? nullptr : &*it;
    }
    const json& require(const char* key, const std::string& why) {
        const json* v = get(key);
        if (!v) c_.fail(at(key), "missing (" + why + ")");
        return *v;
    }

    void finish() {
        for (auto it = j_.begin(); it != j_.end(); ++it) {
            const std::string& k = it.key();
            if (std::any_of(known_.begin(), known_.end(), [&](const char* n) { return k == n; })) continue;
            const std::string p = child(path_, k);
            if (!open_ && !is_extension(k) && !c_.newer_minor) {
                std::string hint;
                for (const std::string known : known_)
                    if (edit_distance(k, known) <= 2 ||
                        (k.size() >= 4 && (known.rfind(k, 0) == 0 || k.rfind(known, 0) == 0))) {
                        hint = " (did you mean \"" + known + "\"?)";
                        break;
                    }
                c_.fail(p, "unknown field" + hint + "; fields of your own must start with \"x_\" or \"x-\"");
            }
            if (nesting_depth(it.value(), c_.limits.max_nesting) > c_.limits.max_nesting)
                c_.fail(p, "nested deeper than " + std::to_string(c_.limits.max_nesting) + " levels");
            sink_.get()[k] = it.value();
        }
    }

private:
    const Ctx& c_;
    const json& j_;
    std::string path_;
    Sink sink_;
    bool open_;
    std::vector<const char*> known_;
};

float to_float(const Ctx& c, const json& v, const std::string& path) {
    if (!v.is_number()) c.fail(path, "must be a number (got " + describe(v) + ")");
    const double d = v.get<double>();
    if (!std::isfinite(d)) c.fail(path, "must be a finite number (got " + fmt(d) + ")");
    if (std::fabs(d) > double(std::numeric_limits<float>::max()))
        c.fail(path, "must be a finite number (got " + fmt(d) + ", too large for a 32-bit float)");
    return float(d);
}

int to_int(const Ctx& c, const json& v, const std::string& path) {
    constexpr double lo = std::numeric_limits<int>::min(), hi = std::numeric_limits<int>::max();
    if (v.is_number_unsigned()) {
        if (v.get<std::uint64_t>() <= std::uint64_t(hi)) return int(v.get<std::uint64_t>());
    } else if (v.is_number_integer()) {
        const std::int64_t i = v.get<std::int64_t>();
        if (i >= std::int64_t(lo) && i <= std::int64_t(hi)) return int(i);
    } else if (v.is_number_float()) {
        const double d = v.get<double>();
        if (std::isfinite(d) && d == std::floor(d) && d >= lo && d <= hi) return int(d);
        if (std::isfinite(d) && d != std::floor(d)) c.fail(path, "must be a whole number (got " + fmt(d) + ")");
    } else {
        c.fail(path, "must be a whole number (got " + describe(v) + ")");
    }
    c.fail(path, "must be a whole number of reasonable size (got " + describe(v) + ")");
}

std::uint64_t to_seed(const Ctx& c, const json& v, const std::string& path) {
    const std::string want = "must be a whole number from 0 to 18446744073709551615 (a number, or a decimal string)";
    if (v.is_number_unsigned()) return v.get<std::uint64_t>();
    if (v.is_number_integer()) {
        const std::int64_t i = v.get<std::int64_t>();
        if (i >= 0) return std::uint64_t(i);
    } else if (v.is_number_float()) {
        const double d = v.get<double>();
        if (std::isfinite(d) && d == std::floor(d) && d >= 0 && d <= kMaxExactInteger) return std::uint64_t(d);
        if (std::isfinite(d) && d == std::floor(d) && d > kMaxExactInteger)
            c.fail(path, want + " (got " + fmt(d) + ", which is not exact: write seeds above 2^53 as strings)");
    } else if (v.is_string()) {
        const std::string& s = v.get_ref<const std::string&>();
        std::uint64_t u = 0;
        const auto r = std::from_chars(s.data(), s.data() + s.size(), u);
        if (!s.empty() && std::isdigit(static_cast<unsigned char>(s[0])) && r.ec == std::errc() &&
            r.ptr == s.data() + s.size())
            return u;
    }
    c.fail(path, want + " (got " + describe(v) + ")");
}

bool to_bool(const Ctx& c, const json& v, const std::string& path) {
    if (!v.is_boolean()) c.fail(path, "must be true or false (got " + describe(v) + ")");
    return v.get<bool>();
}

std::string to_str(const Ctx& c, const json& v, const std::string& path) {
    if (!v.is_string()) c.fail(path, "must be a string (got " + describe(v) + ")");
    const std::string& s = v.get_ref<const std::string&>();
    if (s.find('\0') != std::string::npos) c.fail(path, "must not contain a NUL character");
    return s;
}

template <class E>
E to_enum(const Ctx& c, const json& v, const std::string& path, const char* what, const EnumNames<E>& names) {
    if (!v.is_string())
        c.fail(path, "must be a string, one of " + enum_list(names) + " (got " + describe(v) + ")");
    const std::string& s = v.get_ref<const std::string&>();
    for (const auto& [name, value] : names)
        if (s == name) return value;
    c.fail(path, std::string("unknown ") + what + " " + dump_safe(v) + " (expected one of " + enum_list(names) + ")");
}

std::array<float, 3> to_triple(const Ctx& c, const json& v, const std::string& path, const char* shape) {
    if (!v.is_array() || v.size() != 3)
        c.fail(path, std::string("must be an array ") + shape + " of 3 numbers (got " + describe(v) + ")");
    return {to_float(c, v[0], child(path, 0)), to_float(c, v[1], child(path, 1)), to_float(c, v[2], child(path, 2))};
}

// A number that needs no message: finite and within float range.
inline bool plain_number(const json& v, float& out) {
    if (!v.is_number()) return false;
    const double d = v.get<double>();
    if (!(std::fabs(d) <= double(std::numeric_limits<float>::max()))) return false;
    out = float(d);
    return true;
}

// The opt helpers build the field's path only when there is something to report.
void opt(Obj& o, const char* key, float& out) {
    if (const json* v = o.get(key))
        if (!plain_number(*v, out)) out = to_float(o.ctx(), *v, o.at(key));
}
void opt(Obj& o, const char* key, int& out) {
    if (const json* v = o.get(key)) out = to_int(o.ctx(), *v, o.at(key));
}
void opt(Obj& o, const char* key, bool& out) {
    if (const json* v = o.get(key)) out = v->is_boolean() ? v->get<bool>() : to_bool(o.ctx(), *v, o.at(key));
}
void opt(Obj& o, const char* key, std::string& out) {
    if (const json* v = o.get(key)) out = to_str(o.ctx(), *v, o.at(key));
}
void opt(Obj& o, const char* key, std::uint64_t& out) {
    if (const json* v = o.get(key)) out = to_seed(o.ctx(), *v, o.at(key));
}
void opt(Obj& o, const char* key, Rgb& out) {
    if (const json* v = o.get(key)) {
        if (v->is_array() && v->size() == 3 && plain_number((*v)[0], out.r) && plain_number((*v)[1], out.g) &&
            plain_number((*v)[2], out.b))
            return;
        const auto t = to_triple(o.ctx(), *v, o.at(key), "[r, g, b]");
        out = {t[0], t[1], t[2]};
    }
}
void opt(Obj& o, const char* key, Vec3& out) {
    if (const json* v = o.get(key)) {
        if (v->is_array() && v->size() == 3 && plain_number((*v)[0], out.x) && plain_number((*v)[1], out.y) &&
            plain_number((*v)[2], out.z))
            return;
        const auto t = to_triple(o.ctx(), *v, o.at(key), "[x, y, z]");
        out = {t[0], t[1], t[2]};
    }
}
template <class E>
void opt(Obj& o, const char* key, E& out, const char* what, const EnumNames<E>& names) {
    if (const json* v = o.get(key)) out = to_enum(o.ctx(), *v, o.at(key), what, names);
}

// An array field: checks the type and the size limit.
const json* opt_array(Obj& o, const char* key, std::size_t limit, const char* what) {
    const json* v = o.get(key);
    if (!v) return nullptr;
    if (!v->is_array()) o.ctx().fail(o.at(key), std::string("must be an array of ") + what + " (got " + describe(*v) + ")");
    if (v->size() > limit)
        o.ctx().fail(o.at(key), std::to_string(v->size()) + " " + what + ", over the limit of " + std::to_string(limit));
    return v;
}

// The enumerations a parameter table's row may hold, with what a message calls them.
const EnumNames<PressureMapping>& names_of(PressureMapping) { return kPressures; }
const EnumNames<Scattering>& names_of(Scattering) { return kScatterings; }
const char* what_of(PressureMapping) { return "pressure mapping"; }
const char* what_of(Scattering) { return "scattering mode"; }

// Reads every parameter of a table (pelt/parameters.hpp) present in `o` into `out`.
template <class S>
void read_params(Obj& o, const std::vector<Param<S>>& table, S& out) {
    for (const Param<S>& p : table)
        std::visit(
            [&](auto member) {
                auto& field = out.*member;
                using T = std::decay_t<decltype(field)>;
                if constexpr (std::is_enum_v<T>) opt(o, p.key, field, what_of(T{}), names_of(T{}));
                else opt(o, p.key, field);
            },
            p.member);
}

void read_hair(const Ctx& c, const json& j, const std::string& path, const Sink& sink, HairParams& h) {
    Obj o(c, j, path, sink, false);
    read_params(o, hair_parameters(), h);
    o.finish();
}

void read_depth(const Ctx& c, const json& j, const std::string& path, const Sink& sink, DepthSettings& d) {
    Obj o(c, j, path, sink, false);
    opt(o, "sigmoid_n", d.sigmoid_n);
    opt(o, "sigma_spatial_pct", d.sigma_spatial_pct);
    opt(o, "sigma_intensity_pct", d.sigma_intensity_pct);
    opt(o, "multiplier", d.multiplier);
    opt(o, "reshape", d.reshape);
    opt(o, "boundary_pct", d.boundary_pct);
    opt(o, "suppress_highlights", d.suppress_highlights);
    if (const json* v = o.get("highlights")) {
        Obj h(c, *v, o.at("highlights"), sink.key("highlights"), false);
        opt(h, "method", d.highlights.method, "highlight method", kHighlightMethods);
        opt(h, "ratio_start", d.highlights.ratio_start);
        opt(h, "ratio_full", d.highlights.ratio_full);
        opt(h, "scale_pct", d.highlights.scale_pct);
        opt(h, "grow_pct", d.highlights.grow_pct);
        opt(h, "min_over_average", d.highlights.min_over_average);
        h.finish();
    }
    o.finish();
}

StrokePoint read_point(const Ctx& c, const json& v, const std::string& points_path, const Sink& points_sink,
                       std::size_t i) {
    StrokePoint p;
    // The common case without building any path string: an array of 3 or 6 plain numbers.
    if (v.is_array() && v.size() == 3 && plain_number(v[0], p.x) && plain_number(v[1], p.y) &&
        plain_number(v[2], p.pressure))
        return p;
    if (v.is_array() && v.size() == 6 && plain_number(v[0], p.x) && plain_number(v[1], p.y) &&
        plain_number(v[2], p.pressure) && plain_number(v[3], p.tilt_x) && plain_number(v[4], p.tilt_y) &&
        plain_number(v[5], p.time))
        return p;
    p = StrokePoint{};
    const std::string path = child(points_path, i);
    if (v.is_array()) {
        if (v.size() != 3 && v.size() != 6)
            c.fail(path, "a point must be [x, y, pressure] or [x, y, pressure, tilt_x, tilt_y, time] (got " +
                             std::to_string(v.size()) + " values)");
        p.x = to_float(c, v[0], child(path, 0));
        p.y = to_float(c, v[1], child(path, 1));
        p.pressure = to_float(c, v[2], child(path, 2));
        if (v.size() == 6) {
            p.tilt_x = to_float(c, v[3], child(path, 3));
            p.tilt_y = to_float(c, v[4], child(path, 4));
            p.time = to_float(c, v[5], child(path, 5));
        }
        return p;
    }
    if (!v.is_object())
        c.fail(path, "a point must be [x, y, pressure], [x, y, pressure, tilt_x, tilt_y, time] or an object "
                     "{\"x\": ..., \"y\": ...} (got " + describe(v) + ")");
    Obj o(c, v, path, points_sink.index(i), false);
    p.x = to_float(c, o.require("x", "a point needs x and y"), o.at("x"));
    p.y = to_float(c, o.require("y", "a point needs x and y"), o.at("y"));
    opt(o, "pressure", p.pressure);
    opt(o, "tilt_x", p.tilt_x);
    opt(o, "tilt_y", p.tilt_y);
    opt(o, "time", p.time);
    o.finish();
    return p;
}

void read_stroke(const Ctx& c, const json& j, const std::string& path, const HairParams& layer_defaults, Stroke& s) {
    Obj o(c, j, path, Sink{&s.extra, {}}, true);
    opt(o, "tool", s.tool, "tool", kTools);
    opt(o, "direction", s.direction, "stroke direction", kStrokeDirections);
    opt(o, "radius", s.radius);
    opt(o, "smoothing", s.smoothing);
    opt(o, "seed", s.seed);
    s.params = layer_defaults;
    if (const json* v = o.get("params")) read_hair(c, *v, o.at("params"), o.sink().key("params"), s.params);
    const json& pts = o.require("points", "a stroke needs at least one point");
    const std::string ppath = o.at("points");
    if (pts.is_binary()) {
        // Points packed while the text was parsed (Builder): plain numbers, checked there. Kept
        // beside the JSON they are moved, not copied; in it, 24 bytes a point.
        const auto& b = pts.get_binary();
        if (b.has_subtype() && c.side && b.subtype() < c.side->size()) {
            s.points = std::move((*c.side)[std::size_t(b.subtype())]);
        } else {
            s.points.resize(b.size() / sizeof(StrokePoint));
            std::memcpy(s.points.data(), b.data(), s.points.size() * sizeof(StrokePoint));
        }
        const std::size_t n = s.points.size();
        if (n == 0) c.fail(ppath, "a stroke needs at least one point (got an empty array)");
        if (n > c.limits.max_points_per_stroke)
            c.fail(ppath, std::to_string(n) + " points, over the limit of " + std::to_string(c.limits.max_points_per_stroke));
        // A document parsed from text is read once: its packed points are freed as they are taken.
        if (c.consume) const_cast<json&>(pts) = nullptr;
        o.finish();
        return;
    }
    if (!pts.is_array()) c.fail(ppath, "must be an array of points (got " + describe(pts) + ")");
    if (pts.empty()) c.fail(ppath, "a stroke needs at least one point (got an empty array)");
    if (pts.size() > c.limits.max_points_per_stroke)
        c.fail(ppath, std::to_string(pts.size()) + " points, over the limit of " +
                          std::to_string(c.limits.max_points_per_stroke));
    const Sink points_sink = o.sink().key("points");
    s.points.reserve(pts.size());
    for (std::size_t i = 0; i < pts.size(); ++i) s.points.push_back(read_point(c, pts[i], ppath, points_sink, i));
    o.finish();
}

void read_layer(const Ctx& c, const json& j, const std::string& path, Layer& l) {
    Obj o(c, j, path, Sink{&l.extra, {}}, true);
    // Before 1.2 a layer's hair took no colour from the photo unless asked, with dark roots.
    if (c.legacy_hair) {
        l.defaults.photo_colour = 0.0f;
        l.defaults.root_colour = {0.030f, 0.020f, 0.012f};
    }
    opt(o, "name", l.name);
    opt(o, "visible", l.visible);
    opt(o, "mode", l.mode, "layer mode", kLayerModes);
    opt(o, "matte", l.matte);
    opt(o, "holdout", l.holdout);
    if (const json* v = o.get("modulation")) {
        Obj m(c, *v, o.at("modulation"), o.sink().key("modulation"), false);
        opt(m, "length", l.modulation.length);
        opt(m, "density", l.modulation.density);
        m.finish();
    }
    opt(o, "gravity", l.gravity);
    opt(o, "direction", l.direction, "layer direction", kLayerDirections);
    opt(o, "seed", l.seed);
    opt(o, "shading_model", l.shading_model);
    if (const json* v = o.get("shading")) {
        Obj m(c, *v, o.at("shading"), o.sink().key("shading"), false);
        ShadingParams& sp = l.shading;
        opt(m, "diffuse", sp.diffuse);
        opt(m, "specular", sp.specular);
        opt(m, "exponent", sp.exponent);
        opt(m, "specular_colour", sp.specular_colour);
        opt(m, "secondary", sp.secondary);
        opt(m, "shift_deg", sp.shift_deg);
        opt(m, "width_deg", sp.width_deg);
        opt(m, "roughness", sp.roughness);
        opt(m, "azimuthal_roughness", sp.azimuthal_roughness);
        m.finish();
    }
    opt(o, "undercoat", l.undercoat);
    if (const json* v = o.get("defaults")) read_hair(c, *v, o.at("defaults"), o.sink().key("defaults"), l.defaults);
    if (const json* v = opt_array(o, "strokes", c.limits.max_strokes_per_layer, "strokes")) {
        l.strokes.resize(v->size());
        for (std::size_t i = 0; i < v->size(); ++i)
            read_stroke(c, (*v)[i], child(o.at("strokes"), i), l.defaults, l.strokes[i]);
    }
    o.finish();
}

void read_lights(const Ctx& c, const json& j, const std::string& path, const Sink& sink, LightSettings& L) {
    Obj o(c, j, path, sink, false);
    opt(o, "mode", L.mode, "light mode", kLightModes);
    opt(o, "auto_count", L.auto_count);
    opt(o, "auto_gain", L.auto_gain);
    opt(o, "calibrate", L.calibrate);
    opt(o, "ambient", L.ambient);
    opt(o, "auto_shared_colour", L.auto_shared_colour);
    opt(o, "background_matte", L.background_matte);
    if (const json* v = opt_array(o, "manual", c.limits.max_manual_lights, "lights")) {
        L.manual.resize(v->size());
        for (std::size_t i = 0; i < v->size(); ++i) {
            Obj m(c, (*v)[i], child(o.at("manual"), i), sink.key("manual").index(i), false);
            opt(m, "direction", L.manual[i].direction);
            opt(m, "colour", L.manual[i].colour);
            opt(m, "intensity", L.manual[i].intensity);
            m.finish();
        }
    }
    o.finish();
}

void read_render(const Ctx& c, const json& j, const std::string& path, const Sink& sink, RenderSettings& r) {
    Obj o(c, j, path, sink, false);
    read_params(o, render_parameters(), r);
    o.finish();
}

// ---------------------------------------------------------------------------------------------
// Checking values

struct Check {
    const std::string& source;

    [[noreturn]] void fail(const std::string& path, const std::string& why) const {
        throw InputError(source, (path.empty() ? std::string("top level") : path) + ": " + why);
    }
    void finite(const std::string& path, float v) const {
        if (!std::isfinite(v)) fail(path, "must be a finite number (got " + fmt(v) + ")");
    }
    void range(const std::string& path, float v, float lo, float hi) const {
        finite(path, v);
        if (v < lo || v > hi) fail(path, "must be in [" + fmt(lo) + ", " + fmt(hi) + "] (got " + fmt(v) + ")");
    }
    void positive(const std::string& path, float v, float hi) const {
        finite(path, v);
        if (v <= 0) fail(path, "must be a positive number (got " + fmt(v) + ")");
        if (v > hi) fail(path, "must be at most " + fmt(hi) + " (got " + fmt(v) + ")");
    }
    void irange(const std::string& path, int v, int lo, int hi) const {
        if (v < lo || v > hi)
            fail(path, "must be a whole number in [" + std::to_string(lo) + ", " + std::to_string(hi) + "] (got " +
                           std::to_string(v) + ")");
    }
    void colour(const std::string& path, const Rgb& c) const {
        range(child(path, 0), c.r, 0, 100);
        range(child(path, 1), c.g, 0, 100);
        range(child(path, 2), c.b, 0, 100);
    }
    void direction(const std::string& path, const Vec3& v, const char* why_nonzero) const {
        range(child(path, 0), v.x, -1e6f, 1e6f);
        range(child(path, 1), v.y, -1e6f, 1e6f);
        range(child(path, 2), v.z, -1e6f, 1e6f);
        if (double(v.x) * v.x + double(v.y) * v.y + double(v.z) * v.z < 1e-12)
            fail(path, std::string("must not be the zero vector (") + why_nonzero + ")");
    }
    template <class E>
    void enumeration(const std::string& path, E e, const EnumNames<E>& names) const {
        if (!enum_valid(e, names)) fail(path, "is not one of " + enum_list(names) + " (value " + std::to_string(int(e)) + ")");
    }
    void model(const std::string& path, const std::string& m) const {
        if (!known_model(m)) fail(path, "unknown shading model " + dump_safe(json(m)) + " (expected one of " + model_list() + ")");
    }
};

// Checks every parameter of a table against its row's range (numbers, colours), its names
// (enumerations) or what it names (a shading model). `p`: the object's path in the document.
template <class S>
void check_params(const Check& k, const std::string& p, const std::vector<Param<S>>& table, const S& v) {
    for (const Param<S>& row : table)
        std::visit(
            [&](auto member) {
                const auto& field = v.*member;
                using T = std::decay_t<decltype(field)>;
                const std::string at = child(p, row.key);
                if constexpr (std::is_same_v<T, float>) {
                    if (row.min_exclusive && row.min == 0) k.positive(at, field, float(row.max));
                    else k.range(at, field, float(row.min), float(row.max));
                } else if constexpr (std::is_same_v<T, int>) {
                    k.irange(at, field, int(row.min), int(row.max));
                } else if constexpr (std::is_same_v<T, Rgb>) {
                    for (int c = 0; c < 3; ++c) k.range(child(at, std::size_t(c)), c == 0 ? field.r : c == 1 ? field.g : field.b, float(row.min), float(row.max));
                } else if constexpr (std::is_enum_v<T>) {
                    k.enumeration(at, field, names_of(T{}));
                } else if constexpr (std::is_same_v<T, std::string>) {
                    if (std::string_view(row.key) == "model") k.model(at, field);
                }
            },
            row.member);
}

void check_hair(const Check& k, const std::string& p, const HairParams& h) { check_params(k, p, hair_parameters(), h); }

std::string strip_prefix(std::string m) {
    const std::string prefix = "depth settings: ";
    if (m.rfind(prefix, 0) == 0) m.erase(0, prefix.size());
    return m;
}

// DepthSettings::validate names the problem but not the field; find the field by validating
// each one alone on top of the defaults.
void check_depth(const Check& k, const DepthSettings& d) {
    k.range("depth.highlights.min_over_average", d.highlights.min_over_average, 0, 100);
    k.enumeration("depth.highlights.method", d.highlights.method, kHighlightMethods);
    try {
        d.validate();
    } catch (const Error& e) {
        using Copy = void (*)(DepthSettings&, const DepthSettings&);
        const std::pair<const char*, Copy> fields[] = {
            {"sigmoid_n", [](DepthSettings& t, const DepthSettings& s) { t.sigmoid_n = s.sigmoid_n; }},
            {"sigma_spatial_pct", [](DepthSettings& t, const DepthSettings& s) { t.sigma_spatial_pct = s.sigma_spatial_pct; }},
            {"sigma_intensity_pct", [](DepthSettings& t, const DepthSettings& s) { t.sigma_intensity_pct = s.sigma_intensity_pct; }},
            {"multiplier", [](DepthSettings& t, const DepthSettings& s) { t.multiplier = s.multiplier; }},
            {"reshape", [](DepthSettings& t, const DepthSettings& s) { t.reshape = s.reshape; }},
            {"boundary_pct", [](DepthSettings& t, const DepthSettings& s) { t.boundary_pct = s.boundary_pct; }},
            {"highlights.ratio_start", [](DepthSettings& t, const DepthSettings& s) { t.highlights.ratio_start = s.highlights.ratio_start; }},
            {"highlights.ratio_full", [](DepthSettings& t, const DepthSettings& s) { t.highlights.ratio_full = s.highlights.ratio_full; }},
            {"highlights.scale_pct", [](DepthSettings& t, const DepthSettings& s) { t.highlights.scale_pct = s.highlights.scale_pct; }},
            {"highlights.grow_pct", [](DepthSettings& t, const DepthSettings& s) { t.highlights.grow_pct = s.highlights.grow_pct; }},
        };
        for (const auto& [name, copy] : fields) {
            DepthSettings t;
            copy(t, d);
            try {
                t.validate();
            } catch (const Error& alone) {
                k.fail(std::string("depth.") + name, strip_prefix(alone.what()));
            }
        }
        k.fail("depth", strip_prefix(e.what()));
    }
}

void check_values(const Check& k, const Document& doc) {
    if (doc.photo.empty()) k.fail("photo", "must name the photo (got an empty string)");
    if (doc.active_layer < -1 || (doc.active_layer >= 0 && std::size_t(doc.active_layer) >= doc.layers.size()))
        k.fail("active_layer", "must be the index of one of the " + std::to_string(doc.layers.size()) + " layers (got " +
                                   std::to_string(doc.active_layer) + ")");
    if (is_embedded_image(doc.photo)) {
        try {
            decode_embedded_image(doc.photo);
        } catch (const UsageError& e) {
            k.fail("photo", e.what());
        }
    }
    check_depth(k, doc.depth);
    for (std::size_t li = 0; li < doc.layers.size(); ++li) {
        const Layer& l = doc.layers[li];
        const std::string lp = child("layers", li);
        k.enumeration(child(lp, "mode"), l.mode, kLayerModes);
        k.enumeration(child(lp, "direction"), l.direction, kLayerDirections);
        k.direction(child(lp, "gravity"), l.gravity, "it is the direction hairs fall in");
        k.model(child(lp, "shading_model"), l.shading_model);
        const std::string sp = child(lp, "shading");
        k.range(child(sp, "diffuse"), l.shading.diffuse, 0, 10);
        k.range(child(sp, "specular"), l.shading.specular, 0, 10);
        k.range(child(sp, "exponent"), l.shading.exponent, 1, 10000);
        k.colour(child(sp, "specular_colour"), l.shading.specular_colour);
        k.range(child(sp, "secondary"), l.shading.secondary, 0, 10);
        k.range(child(sp, "shift_deg"), l.shading.shift_deg, -30, 30);
        k.range(child(sp, "width_deg"), l.shading.width_deg, 0.5f, 45);
        k.range(child(sp, "roughness"), l.shading.roughness, 0.01f, 1);
        k.range(child(sp, "azimuthal_roughness"), l.shading.azimuthal_roughness, 0.01f, 1);
        check_hair(k, child(lp, "defaults"), l.defaults);
        for (std::size_t si = 0; si < l.strokes.size(); ++si) {
            const Stroke& s = l.strokes[si];
            const std::string sp = child(child(lp, "strokes"), si);
            k.enumeration(child(sp, "tool"), s.tool, kTools);
            k.enumeration(child(sp, "direction"), s.direction, kStrokeDirections);
            k.positive(child(sp, "radius"), s.radius, 100000);
            k.range(child(sp, "smoothing"), s.smoothing, 0, 1);
            check_hair(k, child(sp, "params"), s.params);
            if (s.points.empty()) k.fail(child(sp, "points"), "a stroke needs at least one point (it has none)");
            const auto out = [](float v, float lo, float hi) { return !(v >= lo && v <= hi); };  // NaN: out
            for (std::size_t pi = 0; pi < s.points.size(); ++pi) {
                const StrokePoint& p = s.points[pi];
                if (!(out(p.x, -1e7f, 1e7f) || out(p.y, -1e7f, 1e7f) || out(p.pressure, 0, 1) ||
                      out(p.tilt_x, -90, 90) || out(p.tilt_y, -90, 90) || out(p.time, 0, 1e7f)))
                    continue;
                const std::string pp = child(child(sp, "points"), pi);
                k.range(child(pp, 0), p.x, -1e7f, 1e7f);
                k.range(child(pp, 1), p.y, -1e7f, 1e7f);
                k.range(child(pp, 2), p.pressure, 0, 1);
                k.range(child(pp, 3), p.tilt_x, -90, 90);
                k.range(child(pp, 4), p.tilt_y, -90, 90);
                k.range(child(pp, 5), p.time, 0, 1e7f);
            }
        }
    }
    const LightSettings& L = doc.lights;
    k.enumeration("lights.mode", L.mode, kLightModes);
    k.irange("lights.auto_count", L.auto_count, 0, 256);
    k.range("lights.auto_gain", L.auto_gain, 0, 100);
    k.range("lights.ambient", L.ambient, 0, 100);
    for (std::size_t i = 0; i < L.manual.size(); ++i) {
        const std::string p = child("lights.manual", i);
        k.direction(child(p, "direction"), L.manual[i].direction, "it points toward the light");
        k.colour(child(p, "colour"), L.manual[i].colour);
        k.range(child(p, "intensity"), L.manual[i].intensity, 0, 1000);
    }
    check_params(k, "render", render_parameters(), doc.render);
}

// ---------------------------------------------------------------------------------------------
// JSON text: a SAX handler that builds the value while tracking where it is, so that nesting,
// duplicate keys and number overflow can be reported with a path.
//
// Memory is bounded while parsing (a DOM costs up to ~60 times its text): stroke points, nearly all
// of a large document, are packed as they arrive into a binary value of 24-byte StrokePoints, sized
// exactly by counting the array's elements ahead in the text; every other value is costed as it is
// built, and the limits on layers, strokes, points and lights are enforced as their arrays grow.
// A document whose structure would pass the memory budget is refused, never half-allocated.

static_assert(sizeof(StrokePoint) == 6 * sizeof(float), "packed points are 6 floats");

// An input iterator over the text that publishes how far the parser has read.
struct TrackedChar {
    using iterator_category = std::input_iterator_tag;
    using value_type = char;
    using difference_type = std::ptrdiff_t;
    using pointer = const char*;
    using reference = const char&;
    const char* p = nullptr;
    const char** at = nullptr;
    reference operator*() const { return *p; }
    TrackedChar& operator++() {
        *at = ++p;
        return *this;
    }
    TrackedChar operator++(int) {
        TrackedChar t = *this;
        ++*this;
        return t;
    }
    bool operator==(const TrackedChar& o) const { return p == o.p; }
    bool operator!=(const TrackedChar& o) const { return p != o.p; }
};

// The number of elements of the array whose '[' was just read: text from `p` to its ']'
// (strings and nesting skipped). Returns SIZE_MAX for text that ends first (the parser reports it).
std::size_t count_elements(const char* p, const char* end) {
    while (p < end && (*p == ' ' || *p == '\n' || *p == '\r' || *p == '\t')) ++p;
    if (p < end && *p == ']') return 0;
    std::size_t n = 1, depth = 0;
    for (; p < end; ++p) {
        const char c = *p;
        if (c == '"') {
            for (++p; p < end && *p != '"'; ++p)
                if (*p == '\\') ++p;
        } else if (c == '[' || c == '{') {
            ++depth;
        } else if (c == ']' || c == '}') {
            if (depth == 0) return n;
            --depth;
        } else if (c == ',' && depth == 0) {
            ++n;
        }
    }
    return std::numeric_limits<std::size_t>::max();
}

class Builder {
public:
    Builder(json& root, const Ctx& c, std::string_view text, JsonShape shape, std::uint64_t budget, PackedPoints* side)
        : root_(root), c_(c), text_(text), shape_(shape), budget_(budget), side_(side) {}

    const char* read_to = nullptr;  // how far the parser has read (TrackedChar)

    bool null() { return packing() ? unpack_then([&] { return value(nullptr); }) : value(nullptr); }
    bool boolean(bool v) { return packing() ? unpack_then([&] { return value(v); }) : value(v); }
    bool number_integer(json::number_integer_t v) { return number(double(v), [&] { return value(v); }); }
    bool number_unsigned(json::number_unsigned_t v) { return number(double(v), [&] { return value(v); }); }
    bool number_float(json::number_float_t v, const std::string&) { return number(v, [&] { return value(v); }); }
    bool string(std::string& v) {
        if (packing()) return unpack_then([&] { return string(v); });
        cost(32 + v.size());
        return value(std::move(v));
    }
    bool binary(json::binary_t& v) { return value(std::move(v)); }
    bool start_object(std::size_t) {
        if (packing()) return unpack_then([&] { return start_object(0); });
        return open(json::object());
    }
    bool start_array(std::size_t) {
        if (packing() && !pack_.in_point && stack_.size() < c_.limits.max_nesting) {
            pack_.in_point = true;
            pack_.n = 0;
            return true;
        }
        if (packing()) return unpack_then([&] { return start_array(0); });
        const bool points = is_points_array();
        if (!open(json::array())) return false;
        if (points) begin_packing();
        return true;
    }
    bool end_object() { return close(); }
    bool end_array() {
        if (packing()) {
            if (pack_.in_point) {
                if (pack_.n != 3 && pack_.n != 6) return unpack_then([&] { return end_array(); });
                StrokePoint q;
                q.x = pack_.v[0], q.y = pack_.v[1], q.pressure = pack_.v[2];
                if (pack_.n == 6) q.tilt_x = pack_.v[3], q.tilt_y = pack_.v[4], q.time = pack_.v[5];
                pack_.pts.push_back(q);
                pack_.in_point = false;
                return true;
            }
            // The points array ends: it becomes one binary value, an index into the side table
            // or the points' bytes.
            if (side_) {
                side_->push_back(std::move(pack_.pts));
                *stack_.back() = json::binary(json::binary_t::container_type{}, std::uint64_t(side_->size() - 1));
            } else {
                json::binary_t::container_type bytes(pack_.pts.size() * sizeof(StrokePoint));
                std::memcpy(bytes.data(), pack_.pts.data(), bytes.size());
                *stack_.back() = json::binary(std::move(bytes));
            }
            pack_ = Packing{};
        }
        return close();
    }
    bool key(std::string& k) {
        json* obj = stack_.back();
        keys_.back() = k;
        if (obj->contains(k)) c_.fail(path(), "duplicate key (each key may appear only once in an object)");
        cost(80 + (k.size() > 15 ? k.size() + 17 : 0));
        slot_ = &(*obj)[k];
        return true;
    }
    bool parse_error(std::size_t position, const std::string& last_token, const nlohmann::json::exception& ex) {
        // The parser's only range error: a number too large for a double (1e999).
        if (ex.id == 406)
            c_.fail(path(), "must be a finite number (got " + last_token + ", which is out of range)");
        // position counts bytes from 1 up to the offending one.
        const std::size_t end = std::min(position > 0 ? position - 1 : 0, text_.size());
        std::size_t line = 1, line_start = 0;
        for (std::size_t i = 0; i < end; ++i)
            if (text_[i] == '\n') ++line, line_start = i + 1;
        std::string detail = ex.what();
        const std::size_t col = detail.find("column ");
        if (col != std::string::npos) {
            const std::size_t colon = detail.find(": ", col);
            if (colon != std::string::npos) detail = detail.substr(colon + 2);
        }
        throw InputError(c_.source, "line " + std::to_string(line) + ", column " + std::to_string(end - line_start + 1) +
                                        ": not valid JSON: " + detail);
    }

    // Where the parser is: the path of the value being read. Each open array but the innermost
    // already holds the open child as its last element.
    std::string path() const {
        std::string p;
        for (std::size_t i = 0; i < stack_.size(); ++i) {
            const std::size_t n = stack_[i]->is_array() ? stack_[i]->size() : 0;
            p = stack_[i]->is_array() ? child(p, i + 1 < stack_.size() ? n - 1 : n) : child(p, keys_[i]);
        }
        if (packing()) {  // the points array is innermost; its packed points are not in the DOM
            p = p.substr(0, p.rfind('['));
            p = child(p, pack_.pts.size());
            if (pack_.in_point) p = child(p, std::size_t(pack_.n));
        }
        return p;
    }

private:
    // A points array being packed: the point being read (its numbers so far) and the bytes.
    struct Packing {
        bool on = false, in_point = false;
        int n = 0;
        float v[6] = {};
        std::vector<StrokePoint> pts;
    };

    bool packing() const { return pack_.on; }

    // Whether the array about to open is a stroke's "points": layers[i].strokes[j].points in a
    // document, [j].points in an array of strokes.
    bool is_points_array() const {
        const std::size_t d = stack_.size();
        if (d == 0 || !stack_[d - 1]->is_object() || keys_[d - 1] != "points") return false;
        if (shape_ == JsonShape::Document)
            return d == 5 && keys_[0] == "layers" && stack_[1]->is_array() && stack_[2]->is_object() && keys_[2] == "strokes" &&
                   stack_[3]->is_array();
        if (shape_ == JsonShape::Strokes) return d == 2 && stack_[0]->is_array();
        return false;
    }

    std::size_t points_limit() const { return c_.limits.max_points_per_stroke; }

    void begin_packing() {
        pack_.on = true;
        const std::size_t n = read_to ? count_elements(read_to, text_.data() + text_.size()) : 0;
        if (n != std::numeric_limits<std::size_t>::max() && n > points_limit())
            c_.fail(path().substr(0, path().rfind('[')),
                    std::to_string(n) + " points, over the limit of " + std::to_string(points_limit()));
        if (n != std::numeric_limits<std::size_t>::max()) {
            cost(n * sizeof(StrokePoint) * (side_ ? 1 : 2));
            pack_.pts.reserve(n);
        }
    }

    // A number: packed when it is a plain float of a point being packed.
    template <class Place>
    bool number(double d, Place&& place) {
        if (packing()) {
            if (pack_.in_point && pack_.n < 6 && std::fabs(d) <= double(std::numeric_limits<float>::max())) {
                pack_.v[pack_.n++] = float(d);
                return true;
            }
            return unpack_then(place);
        }
        return place();
    }

    // Something that is not a plain point: the points packed so far (and the point being read)
    // become ordinary JSON again, and the event is handled as in any array.
    template <class Then>
    bool unpack_then(Then&& then) {
        Packing p = std::move(pack_);
        pack_ = Packing{};
        json& arr = *stack_.back();
        for (const StrokePoint& q : p.pts) {
            const bool six = !(q.tilt_x == 0 && q.tilt_y == 0 && q.time == 0);
            json pt = six ? json::array({q.x, q.y, q.pressure, q.tilt_x, q.tilt_y, q.time}) : json::array({q.x, q.y, q.pressure});
            cost(48 + 32 * pt.size());
            arr.push_back(std::move(pt));
        }
        if (p.in_point) {
            open(json::array());
            for (int k = 0; k < p.n; ++k) value(double(p.v[k]));
        }
        return then();
    }

    // The memory the DOM takes, counted as it grows (16-byte values, vectors growing by doubling,
    // map nodes, heap strings); past the budget the document is refused.
    void cost(std::size_t bytes) {
        used_ += bytes;
        if (used_ > budget_) {
            std::string p = path();
            if (p.size() > 80) p = p.substr(0, 80) + "...";
            c_.fail(p, "the document's structure needs more than " + std::to_string(budget_ >> 20) +
                           " MiB of memory to read, more than its size allows (a document may take about 3 times its "
                           "size; stroke points count at 24 bytes each)");
        }
    }

    // Layers, strokes and lights are refused as soon as their array passes its limit.
    void check_growth(const json& parent) {
        const std::size_t d = stack_.size(), n = parent.size() + 1;
        auto over = [&](std::size_t limit, const char* what) {
            if (n > limit) c_.fail(path(), "more than " + std::to_string(limit) + " " + what + ", over the limit of " + std::to_string(limit));
        };
        if (shape_ == JsonShape::Document) {
            if (d == 2 && keys_[0] == "layers") over(c_.limits.max_layers, "layers");
            else if (d == 4 && keys_[0] == "layers" && keys_[2] == "strokes") over(c_.limits.max_strokes_per_layer, "strokes");
            else if (d == 3 && keys_[0] == "lights" && keys_[1] == "manual") over(c_.limits.max_manual_lights, "lights");
        } else if (shape_ == JsonShape::Strokes && d == 1) {
            over(c_.limits.max_strokes_per_layer, "strokes");
        }
    }

    template <class V>
    json* place(V&& v) {
        if (stack_.empty()) {
            root_ = json(std::forward<V>(v));
            return &root_;
        }
        json* parent = stack_.back();
        if (parent->is_array()) {
            check_growth(*parent);
            cost(32);
            parent->emplace_back(std::forward<V>(v));
            return &parent->back();
        }
        *slot_ = json(std::forward<V>(v));
        return slot_;
    }
    template <class V>
    bool value(V&& v) {
        place(std::forward<V>(v));
        return true;
    }
    bool open(json&& empty) {
        if (stack_.size() >= c_.limits.max_nesting) {
            std::string p = path();
            if (p.size() > 80) p = p.substr(0, 80) + "...";
            c_.fail(p, "arrays and objects nested deeper than " + std::to_string(c_.limits.max_nesting) + " levels");
        }
        cost(48);
        stack_.push_back(place(std::move(empty)));
        keys_.emplace_back();
        return true;
    }
    bool close() {
        stack_.pop_back();
        keys_.pop_back();
        return true;
    }

    json& root_;
    const Ctx& c_;
    std::string_view text_;
    JsonShape shape_;
    std::uint64_t budget_, used_ = 0;
    std::vector<json*> stack_;
    std::vector<std::string> keys_;
    json* slot_ = nullptr;
    PackedPoints* side_;
    Packing pack_;
};

// ---------------------------------------------------------------------------------------------
// Writing

ojson w_num(float v) { return ojson(tidy(v)); }
ojson w_triple(float a, float b, float c) { return ojson::array({tidy(a), tidy(b), tidy(c)}); }
ojson w_seed(std::uint64_t s) { return double(s) < kMaxExactInteger ? ojson(s) : ojson(std::to_string(s)); }

// Extras back into the written object: fields the writer did not produce are added, objects and
// arrays are merged into, and a written field always wins over an extra of the same name.
void merge(ojson& target, const json& patch) {
    if (target.is_object() && patch.is_object()) {
        for (auto it = patch.begin(); it != patch.end(); ++it) {
            const auto f = target.find(it.key());
            if (f == target.end())
                target[it.key()] = ojson(it.value());
            else
                merge(*f, it.value());
        }
    } else if (target.is_array() && patch.is_array()) {
        for (std::size_t i = 0; i < std::min(target.size(), patch.size()); ++i)
            if (!patch[i].is_null()) merge(target[i], patch[i]);
    }
}

// Every parameter of a table, in its order.
template <class S>
ojson w_params(const std::vector<Param<S>>& table, const S& v) {
    ojson o = ojson::object();
    for (const Param<S>& row : table)
        std::visit(
            [&](auto member) {
                const auto& field = v.*member;
                using T = std::decay_t<decltype(field)>;
                if constexpr (std::is_same_v<T, float>) o[row.key] = w_num(field);
                else if constexpr (std::is_same_v<T, Rgb>) o[row.key] = w_triple(field.r, field.g, field.b);
                else if constexpr (std::is_same_v<T, std::uint64_t>) o[row.key] = w_seed(field);
                else if constexpr (std::is_enum_v<T>) o[row.key] = to_string(field);
                else o[row.key] = field;
            },
            row.member);
    return o;
}

ojson w_hair(const HairParams& h) { return w_params(hair_parameters(), h); }

ojson w_point(const StrokePoint& p, bool as_object) {
    if (as_object) {
        ojson o = ojson::object();
        o["x"] = w_num(p.x);
        o["y"] = w_num(p.y);
        o["pressure"] = w_num(p.pressure);
        o["tilt_x"] = w_num(p.tilt_x);
        o["tilt_y"] = w_num(p.tilt_y);
        o["time"] = w_num(p.time);
        return o;
    }
    if (p.tilt_x == 0 && p.tilt_y == 0 && p.time == 0) return ojson::array({tidy(p.x), tidy(p.y), tidy(p.pressure)});
    return ojson::array({tidy(p.x), tidy(p.y), tidy(p.pressure), tidy(p.tilt_x), tidy(p.tilt_y), tidy(p.time)});
}

// A stroke's hair parameters are written as the fields that differ from its layer's defaults
// (the reader starts from those), which keeps documents of many strokes small.
// `shallow`: the points are left out (null), for to_json_text to print them directly.
ojson w_stroke(const Stroke& s, const ojson& layer_defaults, bool shallow) {
    ojson o = ojson::object();
    o["tool"] = to_string(s.tool);
    if (s.direction != StrokeDirection::Stroke) o["direction"] = to_string(s.direction);
    o["radius"] = w_num(s.radius);
    o["smoothing"] = w_num(s.smoothing);
    o["seed"] = w_seed(s.seed);
    ojson params = ojson::object();
    const ojson all = w_hair(s.params);
    for (auto it = all.begin(); it != all.end(); ++it)
        if (const auto f = layer_defaults.find(it.key()); f == layer_defaults.end() || *f != it.value())
            params[it.key()] = it.value();
    o["params"] = std::move(params);
    if (shallow) {
        o["points"] = nullptr;
        merge(o, s.extra);
        return o;
    }
    // A point with kept unknown fields is written as an object, so they have somewhere to go.
    const json* kept = s.extra.is_object() && s.extra.contains("points") && s.extra["points"].is_array()
                           ? &s.extra["points"]
                           : nullptr;
    ojson pts = ojson::array();
    for (std::size_t i = 0; i < s.points.size(); ++i) {
        const bool as_object = kept && i < kept->size() && (*kept)[i].is_object() && !(*kept)[i].empty();
        pts.push_back(w_point(s.points[i], as_object));
    }
    o["points"] = std::move(pts);
    merge(o, s.extra);
    return o;
}

ojson w_layer(const Layer& l, bool shallow) {
    ojson o = ojson::object();
    o["name"] = l.name;
    o["visible"] = l.visible;
    o["mode"] = to_string(l.mode);
    o["matte"] = l.matte;
    if (!l.holdout.empty()) o["holdout"] = l.holdout;
    o["modulation"] = ojson{{"length", l.modulation.length}, {"density", l.modulation.density}};
    o["gravity"] = w_triple(l.gravity.x, l.gravity.y, l.gravity.z);
    if (l.direction != LayerDirection::Gravity) o["direction"] = to_string(l.direction);
    o["seed"] = w_seed(l.seed);
    o["shading_model"] = l.shading_model;
    const ShadingParams& sp = l.shading;
    o["shading"] = ojson{{"diffuse", w_num(sp.diffuse)},
                         {"specular", w_num(sp.specular)},
                         {"exponent", w_num(sp.exponent)},
                         {"specular_colour", w_triple(sp.specular_colour.r, sp.specular_colour.g, sp.specular_colour.b)},
                         {"secondary", w_num(sp.secondary)},
                         {"shift_deg", w_num(sp.shift_deg)},
                         {"width_deg", w_num(sp.width_deg)},
                         {"roughness", w_num(sp.roughness)},
                         {"azimuthal_roughness", w_num(sp.azimuthal_roughness)}};
    o["undercoat"] = l.undercoat;
    o["defaults"] = w_hair(l.defaults);
    ojson strokes = shallow ? ojson(nullptr) : ojson::array();
    if (!shallow)
        for (const Stroke& s : l.strokes) strokes.push_back(w_stroke(s, o["defaults"], false));
    o["strokes"] = std::move(strokes);
    merge(o, l.extra);
    return o;
}

ojson w_depth(const DepthSettings& d) {
    ojson o = ojson::object();
    o["sigmoid_n"] = w_num(d.sigmoid_n);
    o["sigma_spatial_pct"] = w_num(d.sigma_spatial_pct);
    o["sigma_intensity_pct"] = w_num(d.sigma_intensity_pct);
    o["multiplier"] = w_num(d.multiplier);
    o["reshape"] = d.reshape;
    o["boundary_pct"] = w_num(d.boundary_pct);
    o["suppress_highlights"] = d.suppress_highlights;
    ojson h = ojson::object();
    h["method"] = to_string(d.highlights.method);
    h["ratio_start"] = w_num(d.highlights.ratio_start);
    h["ratio_full"] = w_num(d.highlights.ratio_full);
    h["scale_pct"] = w_num(d.highlights.scale_pct);
    h["grow_pct"] = w_num(d.highlights.grow_pct);
    h["min_over_average"] = w_num(d.highlights.min_over_average);
    o["highlights"] = std::move(h);
    return o;
}

ojson w_lights(const LightSettings& L) {
    ojson o = ojson::object();
    o["mode"] = to_string(L.mode);
    o["auto_count"] = L.auto_count;
    o["auto_gain"] = w_num(L.auto_gain);
    o["calibrate"] = L.calibrate;
    o["ambient"] = w_num(L.ambient);
    o["auto_shared_colour"] = L.auto_shared_colour;
    o["background_matte"] = L.background_matte;
    ojson manual = ojson::array();
    for (const DirectionalLight& d : L.manual) {
        ojson m = ojson::object();
        m["direction"] = w_triple(d.direction.x, d.direction.y, d.direction.z);
        m["colour"] = w_triple(d.colour.r, d.colour.g, d.colour.b);
        m["intensity"] = w_num(d.intensity);
        manual.push_back(std::move(m));
    }
    o["manual"] = std::move(manual);
    return o;
}

ojson w_render(const RenderSettings& r) { return w_params(render_parameters(), r); }

ojson to_ordered(const Document& doc, bool shallow) {
    ojson o = ojson::object();
    o["format"] = kDocumentFormatName;
    std::string version = std::to_string(kDocumentVersionMajor) + "." + std::to_string(kDocumentVersionMinor);
    // A document read from a newer minor version claims that version again (see the header).
    if (doc.extra.is_object() && doc.extra.contains("version") && doc.extra["version"].is_string()) {
        Version v;
        if (parse_version(doc.extra["version"].get<std::string>(), v) && v.major == kDocumentVersionMajor &&
            v.minor > kDocumentVersionMinor)
            version = std::to_string(v.major) + "." + std::to_string(v.minor);
    }
    o["version"] = version;
    o["photo"] = doc.photo;
    o["depth"] = w_depth(doc.depth);
    o["depth_edits"] = doc.depth_edits;
    o["lights"] = w_lights(doc.lights);
    o["render"] = w_render(doc.render);
    ojson layers = shallow ? ojson(nullptr) : ojson::array();
    if (!shallow)
        for (const Layer& l : doc.layers) layers.push_back(w_layer(l, false));
    o["layers"] = std::move(layers);
    // Only an index the file can be read back with (a caller that removed layers may not have
    // updated it).
    if (doc.active_layer >= 0 && std::size_t(doc.active_layer) < doc.layers.size()) o["active_layer"] = doc.active_layer;
    merge(o, doc.extra);
    return o;
}

void append_double(std::string& out, double d) {
    if (!std::isfinite(d)) {  // JSON has no NaN or infinity; such a file is refused on reading
        out += "null";
        return;
    }
    char buf[40];
    if (d == std::floor(d) && std::fabs(d) < 1e15) {
        const auto r = std::to_chars(buf, buf + sizeof buf, static_cast<long long>(d));
        out.append(buf, r.ptr);
        out += ".0";
        return;
    }
    const auto r = std::to_chars(buf, buf + sizeof buf, d);
    out.append(buf, r.ptr);
}

// Scalars as JSON text; numbers without going through a serializer each (documents hold millions).
void print_scalar(std::string& out, const ojson& v) {
    char buf[40];
    switch (v.type()) {
        case ojson::value_t::number_float: append_double(out, v.get<double>()); return;
        case ojson::value_t::number_integer: {
            const auto r = std::to_chars(buf, buf + sizeof buf, v.get<std::int64_t>());
            out.append(buf, r.ptr);
            return;
        }
        case ojson::value_t::number_unsigned: {
            const auto r = std::to_chars(buf, buf + sizeof buf, v.get<std::uint64_t>());
            out.append(buf, r.ptr);
            return;
        }
        case ojson::value_t::boolean: out += v.get<bool>() ? "true" : "false"; return;
        case ojson::value_t::null: out += "null"; return;
        default: out += v.dump(-1, ' ', false, ojson::error_handler_t::replace); return;
    }
}

void print(std::string& out, const ojson& v, int indent);

void indent_to(std::string& out, int indent) { out.append(std::size_t(indent), ' '); }

// An object, two-space indented; the value of `special` (a placeholder) is printed by `print_special`.
void print_object(std::string& out, const ojson& v, int indent, const char* special = nullptr,
                  const std::function<void(int)>& print_special = {}) {
    if (v.empty()) {
        out += "{}";
        return;
    }
    out += "{\n";
    bool first = true;
    for (auto it = v.begin(); it != v.end(); ++it) {
        if (!first) out += ",\n";
        first = false;
        indent_to(out, indent + 2);
        print_scalar(out, ojson(it.key()));
        out += ": ";
        if (special && it.key() == special)
            print_special(indent + 2);
        else
            print(out, it.value(), indent + 2);
    }
    out += "\n";
    indent_to(out, indent);
    out += "}";
}

// An array of `n` structured elements, one per line; `element(i, indent)` prints one.
void print_array(std::string& out, std::size_t n, int indent, const std::function<void(std::size_t, int)>& element) {
    if (n == 0) {
        out += "[]";
        return;
    }
    out += "[\n";
    for (std::size_t i = 0; i < n; ++i) {
        if (i) out += ",\n";
        indent_to(out, indent + 2);
        element(i, indent + 2);
    }
    out += "\n";
    indent_to(out, indent);
    out += "]";
}

// Two-space indentation; arrays holding only scalars (points, colours, vectors) on one line.
void print(std::string& out, const ojson& v, int indent) {
    if (v.is_object()) {
        print_object(out, v, indent);
    } else if (v.is_array()) {
        const bool flat = std::none_of(v.begin(), v.end(), [](const ojson& e) { return e.is_structured(); });
        if (flat && !v.empty()) {
            out += "[";
            for (std::size_t i = 0; i < v.size(); ++i) {
                if (i) out += ", ";
                print_scalar(out, v[i]);
            }
            out += "]";
            return;
        }
        print_array(out, v.size(), indent, [&](std::size_t i, int in) { print(out, v[i], in); });
    } else {
        print_scalar(out, v);
    }
}

// A stroke's points as print(w_stroke(...)["points"]) would print them.
void print_points(std::string& out, const Stroke& s, int indent) {
    const json* kept = s.extra.is_object() && s.extra.contains("points") && s.extra["points"].is_array()
                           ? &s.extra["points"]
                           : nullptr;
    print_array(out, s.points.size(), indent, [&](std::size_t i, int in) {
        const StrokePoint& p = s.points[i];
        if (kept && i < kept->size() && (*kept)[i].is_object() && !(*kept)[i].empty()) {
            ojson o = w_point(p, true);
            merge(o, (*kept)[i]);
            print(out, o, in);
            return;
        }
        const bool six = !(p.tilt_x == 0 && p.tilt_y == 0 && p.time == 0);
        out += '[';
        append_double(out, tidy(p.x));
        out += ", ";
        append_double(out, tidy(p.y));
        out += ", ";
        append_double(out, tidy(p.pressure));
        if (six) {
            out += ", ";
            append_double(out, tidy(p.tilt_x));
            out += ", ";
            append_double(out, tidy(p.tilt_y));
            out += ", ";
            append_double(out, tidy(p.time));
        }
        out += ']';
    });
}

fs::path absolute_dir(const fs::path& p) {
    std::error_code ec;
    fs::path a = p.empty() ? fs::current_path(ec) : fs::absolute(p, ec);
    if (ec) a = p;
    a = a.lexically_normal();
    if (!a.has_filename() && a.has_relative_path()) a = a.parent_path();  // drop a trailing '/'
    return a;
}

[[noreturn]] void write_failed(const std::string& path, const std::string& why) {
    throw ProcessingError(path + ": cannot write: " + why);
}

}  // namespace

// ---------------------------------------------------------------------------------------------

namespace {
Document parse_document_impl(const nlohmann::json& j, const std::string& source_name, const DocumentLimits& limits, bool consume,
                             PackedPoints* side);
}  // namespace

Document parse_document(const nlohmann::json& j, const std::string& source_name, const DocumentLimits& limits) {
    return parse_document_impl(j, source_name, limits, false, nullptr);
}

Document parse_document(nlohmann::json&& j, const std::string& source_name, const DocumentLimits& limits, PackedPoints* side) {
    return parse_document_impl(j, source_name, limits, true, side);
}

namespace {
Document parse_document_impl(const nlohmann::json& j, const std::string& source_name, const DocumentLimits& limits, bool consume,
                             PackedPoints* side) {
    Ctx c{source_name, limits};
    c.consume = consume;
    c.side = side;
    if (!j.is_object()) c.fail("", "a Pelt document must be a JSON object (got " + describe(j) + ")");

    // Format and version come first: a file of another format or a newer major version gets that
    // message, not a complaint about some field it was never meant to have.
    const auto f = j.find("format");
    if (f == j.end()) c.fail("format", std::string("missing: not a Pelt document (expected \"format\": \"") + kDocumentFormatName + "\")");
    if (!f->is_string() || f->get_ref<const std::string&>() != kDocumentFormatName)
        c.fail("format", std::string("expected \"") + kDocumentFormatName + "\" (got " + describe(*f) + ")");
    const auto vj = j.find("version");
    if (vj == j.end()) c.fail("version", "missing (expected \"MAJOR.MINOR\", e.g. \"1.0\")");
    Version v;
    if (!vj->is_string() || !parse_version(vj->get_ref<const std::string&>(), v))
        c.fail("version", "must be a string \"MAJOR.MINOR\", e.g. \"1.0\" (got " + describe(*vj) + ")");
    const std::string reads = std::to_string(kDocumentVersionMajor) + ".x";
    if (v.major > kDocumentVersionMajor)
        c.fail("version", "this file needs Pelt document format version " + std::to_string(v.major) +
                              " (it says " + dump_safe(*vj) + ") and this build reads " + reads +
                              "; open it with a newer Pelt");
    if (v.major < kDocumentVersionMajor)
        c.fail("version", "unknown format version " + dump_safe(*vj) + "; this build reads " + reads);
    c.newer_minor = v.minor > kDocumentVersionMinor;
    c.legacy_hair = v.minor < 2;

    Document d;
    if (v.minor < 5) d.render.match_plate = false;  // older than 1.5: its renders keep their pixels
    if (v.minor < 6) d.lights.auto_shared_colour = false;  // older than 1.6: the same
    if (v.minor < 7) d.render.noise_threshold = 0.0f;  // older than 1.7: the same
    if (v.minor == 7) d.render.noise_threshold = 0.45f;  // 1.7's default (1.8: 0.35)
    Obj o(c, j, "", Sink{&d.extra, {}}, true);
    o.get("format");
    o.get("version");
    d.photo = to_str(c, o.require("photo", "the photo the fur is painted into"), "photo");
    if (const json* x = o.get("depth")) read_depth(c, *x, "depth", Sink{&d.extra, {"depth"}}, d.depth);
    if (const json* x = o.get("depth_edits")) d.depth_edits = to_str(c, *x, "depth_edits");
    if (const json* x = o.get("lights")) read_lights(c, *x, "lights", Sink{&d.extra, {"lights"}}, d.lights);
    if (const json* x = o.get("render")) read_render(c, *x, "render", Sink{&d.extra, {"render"}}, d.render);
    const json& layers = o.require("layers", "the fur layers; [] for none yet");
    if (!layers.is_array()) c.fail("layers", "must be an array of layers (got " + describe(layers) + ")");
    if (layers.size() > limits.max_layers)
        c.fail("layers", std::to_string(layers.size()) + " layers, over the limit of " + std::to_string(limits.max_layers));
    d.layers.resize(layers.size());
    for (std::size_t i = 0; i < layers.size(); ++i) read_layer(c, layers[i], child("layers", i), d.layers[i]);
    if (const json* x = o.get("active_layer")) d.active_layer = to_int(c, *x, "active_layer");
    o.finish();
    if (c.newer_minor) d.extra["version"] = std::to_string(v.major) + "." + std::to_string(v.minor);

    check_document(d, source_name);
    return d;
}
}  // namespace

nlohmann::json parse_json_text(std::string_view text, const std::string& source_name, const DocumentLimits& limits,
                               JsonShape shape, PackedPoints* side) {
    Ctx c{source_name, limits};
    if (text.size() > limits.max_file_bytes)
        c.fail("", "the document is " + std::to_string(text.size()) + " bytes, over the limit of " +
                       std::to_string(limits.max_file_bytes));
    json root;
    const std::uint64_t budget = limits.max_parse_bytes ? limits.max_parse_bytes : 3 * std::uint64_t(text.size()) + (16u << 20);
    Builder b(root, c, text, shape, budget, side);
    b.read_to = text.data();
    try {
        TrackedChar first{text.data(), &b.read_to}, last{text.data() + text.size(), &b.read_to};
        json::sax_parse(first, last, &b, json::input_format_t::json, true, false);
    } catch (const nlohmann::json::exception& e) {
        c.fail(b.path(), std::string("not valid JSON: ") + e.what());
    } catch (const std::bad_alloc&) {
        c.fail(b.path(), "not enough memory to read the document");
    }
    return root;
}

Document parse_document_text(std::string_view text, const std::string& source_name, const DocumentLimits& limits) {
    PackedPoints side;
    return parse_document(parse_json_text(text, source_name, limits, JsonShape::Document, &side), source_name, limits, &side);
}

Document load_document(const std::string& path, const DocumentLimits& limits) {
    std::error_code ec;
    const fs::file_status st = fs::status(path, ec);
    if (ec && ec != std::errc::no_such_file_or_directory) throw InputError(path, "cannot be opened: " + ec.message());
    if (ec || !fs::exists(st)) throw InputError(path, "file not found");
    if (fs::is_directory(st)) throw InputError(path, "is a folder, not a document file");
    if (!fs::is_regular_file(st)) throw InputError(path, "is not a regular file");
    const std::uintmax_t size = fs::file_size(path, ec);
    if (ec) throw InputError(path, "cannot read the file size: " + ec.message());
    if (size == 0) throw InputError(path, "file is empty (0 bytes)");
    if (size > limits.max_file_bytes)
        throw InputError(path, "file is " + std::to_string(size) + " bytes, over the limit of " +
                                   std::to_string(limits.max_file_bytes) + " bytes for a document");
    // Reading takes up to about 4 times the file (the text, then its packed points): a file this
    // machine cannot hold that way is refused before a byte is read.
    const long pages = ::sysconf(_SC_PHYS_PAGES), page = ::sysconf(_SC_PAGE_SIZE);
    if (pages > 0 && page > 0 && 4.0 * double(size) > 0.8 * double(pages) * double(page))
        throw InputError(path, "file is " + std::to_string(size) + " bytes; reading it may take 4 times that, more than this machine's memory");
    std::ifstream in(path, std::ios::binary);
    if (!in) throw InputError(path, std::string("cannot be opened for reading: ") + std::strerror(errno));
    std::string text(std::size_t(size), '\0');
    in.read(text.data(), std::streamsize(size));
    text.resize(std::size_t(in.gcount()));
    if (in.bad()) throw InputError(path, "read error");
    if (text.size() >= 2 && text[0] == 'P' && text[1] == 'K')
        throw InputError(path, "is a zip archive (a .pelt project?), not a JSON document");

    // The text goes before the document is built from its JSON: reading never holds both the text
    // and the document.
    PackedPoints side;
    json j = parse_json_text(text, path, limits, JsonShape::Document, &side);
    std::string().swap(text);
    Document d = parse_document(std::move(j), path, limits, &side);
    d.base_dir = absolute_dir(fs::path(path).parent_path());
    return d;
}

nlohmann::json to_json(const Document& doc) { return nlohmann::json(to_ordered(doc, false)); }

namespace {
std::string json_text(const Document& doc, const std::vector<std::string>* strokes_entries) {
    // The same text as print(to_ordered(doc)), but strokes and points are printed straight from
    // the document instead of through one JSON value per point.
    std::string out;
    const ojson top = to_ordered(doc, true);
    print_object(out, top, 0, "layers", [&](int in1) {
        print_array(out, doc.layers.size(), in1, [&](std::size_t li, int in2) {
            const Layer& l = doc.layers[li];
            const ojson lo = w_layer(l, true);
            print_object(out, lo, in2, "strokes", [&](int in3) {
                if (strokes_entries) {
                    out += ojson(strokes_entries->at(li)).dump();
                    return;
                }
                print_array(out, l.strokes.size(), in3, [&](std::size_t si, int in4) {
                    const Stroke& s = l.strokes[si];
                    print_object(out, w_stroke(s, lo.at("defaults"), true), in4, "points",
                                 [&](int in5) { print_points(out, s, in5); });
                });
            });
        });
    });
    out += "\n";
    return out;
}
}  // namespace

std::string to_json_text(const Document& doc) { return json_text(doc, nullptr); }

std::string to_json_text(const Document& doc, const std::vector<std::string>& strokes_entries) {
    if (strokes_entries.size() != doc.layers.size())
        throw UsageError("to_json_text: " + std::to_string(strokes_entries.size()) + " strokes entries for " +
                         std::to_string(doc.layers.size()) + " layers");
    return json_text(doc, &strokes_entries);
}

Document rebase_document(const Document& doc, const fs::path& new_base_dir) {
    Document r = doc;
    const fs::path from = absolute_dir(doc.base_dir), to = absolute_dir(new_base_dir);
    r.base_dir = to;
    if (from == to) return r;
    auto fix = [&](std::string& s) {
        if (s.empty() || is_embedded_image(s)) return;
        const fs::path p(s);
        if (p.is_absolute()) return;
        const fs::path a = (from / p).lexically_normal();
        const fs::path rel = a.lexically_relative(to);
        s = rel.empty() ? a.generic_string() : rel.generic_string();
    };
    fix(r.photo);
    fix(r.depth_edits);
    for (Layer& l : r.layers) {
        fix(l.matte);
        fix(l.holdout);
        fix(l.modulation.length);
        fix(l.modulation.density);
    }
    fix(r.lights.background_matte);
    return r;
}

void save_document(const Document& doc, const std::string& path) {
    const fs::path target = fs::path(path);
    std::error_code ec;
    if (target.filename().empty()) write_failed(path, "names a folder, not a file");
    if (fs::is_directory(target, ec)) write_failed(path, "is a folder");
    const fs::path dir = absolute_dir(target.parent_path());
    if (!fs::is_directory(dir, ec)) write_failed(path, "folder '" + dir.string() + "' does not exist");

    const std::string text = to_json_text(rebase_document(doc, dir));

    AtomicFile out(path);  // temporary beside the target, fsync, rename
    out.write(text);
    out.commit();
}

void check_document(const Document& doc, const std::string& source_name) { check_values(Check{source_name}, doc); }

void validate_document(const Document& doc, int image_width, int image_height, const std::string& source_name) {
    if (image_width <= 0 || image_height <= 0)
        throw UsageError("validate_document: the image size must be positive (got " + std::to_string(image_width) +
                         " x " + std::to_string(image_height) + ")");
    const Check k{source_name};
    check_values(k, doc);
    const double slack = 0.1 * std::max(image_width, image_height);
    for (std::size_t li = 0; li < doc.layers.size(); ++li)
        for (std::size_t si = 0; si < doc.layers[li].strokes.size(); ++si) {
            const Stroke& s = doc.layers[li].strokes[si];
            const double margin = double(s.radius) + slack;
            for (std::size_t pi = 0; pi < s.points.size(); ++pi) {
                const StrokePoint& p = s.points[pi];
                if (p.x >= -margin && p.x <= image_width + margin && p.y >= -margin && p.y <= image_height + margin)
                    continue;
                k.fail(child(child(child(child("layers", li), "strokes"), si), "points") + "[" + std::to_string(pi) + "]",
                       "point (" + fmt(p.x) + ", " + fmt(p.y) + ") is far outside the " + std::to_string(image_width) +
                           " x " + std::to_string(image_height) + " photo (a point may lie at most " +
                           fmt(float(margin)) + " px beyond its edges: the brush radius " + fmt(s.radius) +
                           " plus 10% of the larger side)");
            }
        }
}

}  // namespace pelt
