// The whole picture's fit, kept for renders of its regions (pelt/scene_fit.hpp): its key, the
// digest of a groom, and the bytes of data/cache/fit.bin.
#include "pelt/scene_fit.hpp"

#include <bit>
#include <cmath>
#include <cstring>
#include <fstream>
#include <sstream>

#include "pelt/document_json.hpp"
#include "pelt/error.hpp"
#include "random.hpp"

namespace pelt {

namespace {

constexpr const char* kFitEntry = "data/cache/fit.bin";
constexpr char kMagic[8] = {'P', 'E', 'L', 'T', 'F', 'I', 'T', '\0'};

std::uint64_t hash_bytes(const unsigned char* p, std::size_t n, std::uint64_t h) {
    h = mix64(h ^ n);
    std::size_t i = 0;
    for (; i + 8 <= n; i += 8) {
        std::uint64_t v;
        std::memcpy(&v, p + i, 8);
        h = mix64(h ^ v);
    }
    std::uint64_t tail = 0;
    std::memcpy(&tail, p + i, n - i);
    return mix64(h ^ tail ^ 0x9e3779b97f4a7c15ull);
}

std::uint64_t hash_string(const std::string& s, std::uint64_t h) {
    return hash_bytes(reinterpret_cast<const unsigned char*>(s.data()), s.size(), h);
}

template <class T>
std::uint64_t hash_array(const HairArray<T>& a, std::uint64_t h) {
    return hash_bytes(reinterpret_cast<const unsigned char*>(a.data()), a.size() * sizeof(T), h);
}

// The bytes an image reference stands for: a project entry, an embedded image's text, or a file.
std::uint64_t ref_digest(const Document& doc, const std::string& ref, std::uint64_t h) {
    h = hash_string(ref.empty() ? std::string("-") : std::string("+"), h);
    if (ref.empty()) return h;
    if (const auto* entry = doc.archive ? doc.archive->find(ref) : nullptr) return hash_bytes(entry->data(), entry->size(), h);
    if (is_embedded_image(ref)) return hash_string(ref, h);
    std::ifstream in(doc.resolve(ref), std::ios::binary);
    if (!in) throw InputError(doc.resolve(ref), "cannot be read (for the fit's key)");
    std::ostringstream s;
    s << in.rdbuf();
    return hash_string(s.str(), h);
}

// Writing and reading little-endian values.
struct Writer {
    std::vector<unsigned char> out;
    template <class T>
    void put(T v) {
        static_assert(std::endian::native == std::endian::little, "fit.bin is written little-endian");
        const auto* p = reinterpret_cast<const unsigned char*>(&v);
        out.insert(out.end(), p, p + sizeof(T));
    }
    void rgb(Rgb c) { put(c.r), put(c.g), put(c.b); }
    void rig(const LightRig& r) {
        put(std::uint32_t(r.lights.size()));
        for (const Light& l : r.lights) {
            put(l.direction.x), put(l.direction.y), put(l.direction.z);
            rgb(l.colour);
            put(std::uint8_t(l.added));
        }
        rgb(r.ambient);
        put(std::uint8_t(r.neutral));
    }
};

struct Reader {
    const std::vector<unsigned char>& in;
    const std::string& source;
    std::size_t at = 0;
    [[noreturn]] void fail(const std::string& why) const { throw InputError(source, std::string(kFitEntry) + ": " + why); }
    template <class T>
    T get() {
        if (in.size() - at < sizeof(T)) fail("is truncated (" + std::to_string(in.size()) + " bytes)");
        T v;
        std::memcpy(&v, in.data() + at, sizeof(T));
        at += sizeof(T);
        return v;
    }
    float finite() {
        const float v = get<float>();
        if (!std::isfinite(v)) fail("holds a value that is not a number");
        return v;
    }
    bool flag() {
        const std::uint8_t v = get<std::uint8_t>();
        if (v > 1) fail("holds a flag that is neither 0 nor 1");
        return v != 0;
    }
    // A count of items of `bytes` each that the rest of the entry can hold.
    std::size_t count(std::size_t bytes, std::uint64_t most) {
        const std::uint64_t n = get<std::uint64_t>();
        if (n > most || n > (in.size() - at) / bytes) fail("holds a count (" + std::to_string(n) + ") larger than the entry");
        return std::size_t(n);
    }
    Rgb rgb() {
        Rgb c;
        c.r = finite(), c.g = finite(), c.b = finite();
        if (c.r < 0 || c.g < 0 || c.b < 0) fail("holds a negative light");
        return c;
    }
    LightRig rig() {
        LightRig r;
        const std::uint32_t n = get<std::uint32_t>();
        if (n > 4096 || n > (in.size() - at) / 25) fail("holds too many lights (" + std::to_string(n) + ")");
        r.lights.resize(n);
        for (Light& l : r.lights) {
            l.direction.x = finite(), l.direction.y = finite(), l.direction.z = finite();
            const float len = std::sqrt(l.direction.x * l.direction.x + l.direction.y * l.direction.y + l.direction.z * l.direction.z);
            if (!(std::abs(len - 1.0f) < 1e-3f)) fail("holds a light direction that is not a unit vector");
            l.colour = rgb();
            l.added = flag();
        }
        r.ambient = rgb();
        r.neutral = flag();
        return r;
    }
};

}  // namespace

std::uint64_t groom_digest(const Groom& g) {
    std::uint64_t h = 0x6772726f6f6dull;
    h = hash_array(g.points, h);
    h = hash_array(g.first, h);
    h = hash_array(g.segments, h);
    h = hash_array(g.normal, h);
    h = hash_array(g.root_colour, h);
    h = hash_array(g.tip_colour, h);
    h = hash_array(g.seed, h);
    h = hash_array(g.layer, h);
    return hash_array(g.source, h);
}

std::string fit_key(const Scene& scene, const FitInputs& in) {
    Document doc = scene.doc;
    doc.active_layer = -1;  // where the app paints next changes no pixel
    std::uint64_t h = hash_string("pelt-fit " + std::to_string(kSceneFitFormat) + " " PELT_VERSION, 0x7363656e65ull);
    h = hash_string(to_json(doc).dump(), h);
    h = ref_digest(doc, doc.photo, h);
    h = ref_digest(doc, doc.depth_edits, h);
    h = ref_digest(doc, doc.lights.background_matte, h);
    for (const Layer& l : doc.layers) {
        h = ref_digest(doc, l.matte, h);
        h = ref_digest(doc, l.holdout, h);
        h = ref_digest(doc, l.modulation.length, h);
        h = ref_digest(doc, l.modulation.density, h);
    }
    // The options the calibration's passes and the fitted rig see. Not the samples, the seed, the
    // region or the pixel step: the passes set their own.
    std::ostringstream o;
    o.precision(9);
    if (in.options) {
        const RenderOptions& r = *in.options;
        o << "w" << r.min_width << " s" << r.shadows << r.shadow_on_photo << " l" << r.max_layers << " m" << int(r.scattering) << " b"
          << r.bounces << " f" << r.fit_dual << " o" << r.shadow_opacity << " t" << r.stochastic_shadows << r.all_lights << r.fibre_shadows
          << " p" << r.match_plate << " n" << r.noise_share << "/" << r.noise_threshold << " d" << r.dual_scale.size();
        for (float k : r.dual_scale) o << "," << k;
        o << " M";
        for (ShadingModel m : r.layer_models) o << int(m) << ",";
        o << " S";
        for (const ShadingParams& p : r.layer_shading)
            o << p.diffuse << "," << p.specular << "," << p.exponent << "," << p.specular_colour.r << "," << p.specular_colour.g << ","
              << p.specular_colour.b << "," << p.secondary << "," << p.shift_deg << "," << p.width_deg << "," << p.roughness << ","
              << p.azimuthal_roughness << ";";
        o << " U";
        for (std::uint8_t u : r.layer_undercoat) o << int(u);
    }
    o << " L" << in.light_mode << " C" << in.calibrate << "/" << in.calibration_step;
    h = hash_string(o.str(), h);
    char buf[40];
    std::snprintf(buf, sizeof buf, "%d-%016llx", kSceneFitFormat, static_cast<unsigned long long>(h));
    return buf;
}

std::vector<unsigned char> encode_scene_fit(const SceneFit& f) {
    Writer w;
    w.out.insert(w.out.end(), kMagic, kMagic + 8);
    w.put(std::uint32_t(kSceneFitFormat));
    w.put(std::uint64_t(f.key.size()));
    w.out.insert(w.out.end(), f.key.begin(), f.key.end());
    w.rig(f.rig_before);
    w.rig(f.rig_after);
    w.put(std::uint8_t(f.calibrated));
    w.put(f.groom_digest);
    w.put(f.hairs);
    w.put(std::uint64_t(f.dual_scale.size()));
    for (float k : f.dual_scale) w.put(k);
    w.put(std::uint8_t(f.plate_measured));
    w.put(f.plate.blur_px), w.put(f.plate.chroma_blur_px), w.put(f.plate.grain), w.put(f.plate.chroma_grain);
    w.put(std::uint64_t(f.plate.edges)), w.put(std::uint64_t(f.plate.chroma_edges)), w.put(std::uint64_t(f.plate.flat));
    w.put(f.noise_threshold);
    const CalibrationReport& r = f.report;
    w.put(std::int32_t(r.passes)), w.put(std::int32_t(r.pixel_step)), w.put(r.light_scale), w.put(std::uint64_t(r.hairs));
    w.put(std::uint64_t(r.luminance_ratio.size()));
    for (double v : r.luminance_ratio) w.put(v);
    w.put(std::uint64_t(r.dual_scale.size()));
    for (float k : r.dual_scale) w.put(k);
    w.put(std::uint64_t(f.root_colour.size()));
    for (std::size_t h = 0; h < f.root_colour.size(); ++h) w.put(f.root_colour[h]), w.put(f.tip_colour[h]);
    return std::move(w.out);
}

SceneFit decode_scene_fit(const std::vector<unsigned char>& bytes, const std::string& source) {
    Reader r{bytes, source};
    if (bytes.size() < 12 || std::memcmp(bytes.data(), kMagic, 8) != 0) r.fail("is not a Pelt fit (its first bytes are not PELTFIT)");
    r.at = 8;
    const std::uint32_t format = r.get<std::uint32_t>();
    if (format != std::uint32_t(kSceneFitFormat))
        r.fail("is fit format " + std::to_string(format) + ", this Pelt reads " + std::to_string(kSceneFitFormat) + " (prepare it again)");
    SceneFit f;
    const std::size_t key_bytes = r.count(1, 256);
    f.key.assign(reinterpret_cast<const char*>(bytes.data() + r.at), key_bytes);
    r.at += key_bytes;
    f.rig_before = r.rig();
    f.rig_after = r.rig();
    if (f.rig_before.lights.size() != f.rig_after.lights.size()) r.fail("holds rigs of different sizes before and after the calibration");
    f.calibrated = r.flag();
    f.groom_digest = r.get<std::uint64_t>();
    f.hairs = r.get<std::uint64_t>();
    f.dual_scale.resize(r.count(4, 1u << 20));
    for (float& k : f.dual_scale)
        if (!((k = r.finite()) > 0)) r.fail("holds a dual scattering factor that is not above 0");
    if (f.dual_scale.size() % kDualScaleBins != 0) r.fail("holds dual scattering factors that are not whole layers");
    f.plate_measured = r.flag();
    f.plate.blur_px = r.finite(), f.plate.chroma_blur_px = r.finite(), f.plate.grain = r.finite(), f.plate.chroma_grain = r.finite();
    f.plate.edges = std::size_t(r.get<std::uint64_t>()), f.plate.chroma_edges = std::size_t(r.get<std::uint64_t>());
    f.plate.flat = std::size_t(r.get<std::uint64_t>());
    if (f.plate.blur_px < 0 || f.plate.chroma_blur_px < 0 || f.plate.grain < 0 || f.plate.chroma_grain < 0) r.fail("holds negative plate optics");
    f.noise_threshold = r.finite();
    if (f.noise_threshold < 0) r.fail("holds a negative noise threshold");
    CalibrationReport& c = f.report;
    c.passes = r.get<std::int32_t>(), c.pixel_step = r.get<std::int32_t>();
    c.light_scale = r.finite();
    c.hairs = std::size_t(r.get<std::uint64_t>());
    if (c.passes < 0 || c.pixel_step < 1 || !(c.light_scale > 0)) r.fail("holds a calibration report out of range");
    c.luminance_ratio.resize(r.count(8, 1024));
    for (double& v : c.luminance_ratio)
        if (!std::isfinite(v = r.get<double>())) r.fail("holds a value that is not a number");
    c.dual_scale.resize(r.count(4, 1u << 20));
    for (float& k : c.dual_scale) k = r.finite();
    const std::size_t n = r.count(8, f.hairs);
    if (f.calibrated && n != f.hairs) r.fail("holds " + std::to_string(n) + " hair colours for " + std::to_string(f.hairs) + " hairs");
    f.root_colour.resize(n);
    f.tip_colour.resize(n);
    for (std::size_t h = 0; h < n; ++h) f.root_colour[h] = r.get<std::uint32_t>(), f.tip_colour[h] = r.get<std::uint32_t>();
    if (r.at != bytes.size()) r.fail("has " + std::to_string(bytes.size() - r.at) + " bytes after its end");
    return f;
}

bool stored_scene_fit(const Document& doc, const std::string& source, SceneFit& out) {
    if (!doc.archive || doc.archive->fit_key.empty()) return false;
    const auto* bytes = doc.archive->find(kFitEntry);
    if (!bytes) return false;
    out = decode_scene_fit(*bytes, source);
    if (out.key != doc.archive->fit_key)
        throw InputError(source, std::string(kFitEntry) + ": its key is not the one stack.xml gives it (the file was put together from two)");
    return true;
}

}  // namespace pelt
