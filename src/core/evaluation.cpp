#include "pelt/evaluation.hpp"

#include <cmath>
#include <cstdint>
#include <filesystem>
#include <tuple>

#include <opencv2/imgproc.hpp>

#include "pelt/depth.hpp"
#include "pelt/document.hpp"
#include "pelt/error.hpp"
#include "pelt/image_edit.hpp"
#include "pelt/image_io.hpp"
#include "pelt/image_metrics.hpp"
#include "pelt/pipeline.hpp"

namespace pelt {

DepthSettings paper_same_settings() {
    DepthSettings d;
    d.sigma_spatial_pct = 1.2f;
    d.sigma_intensity_pct = 16.8f;
    d.multiplier = 0.35f;
    return d;
}

double masked_rmse(const Image& a, const Image& b, const Image& matte, bool aligned) {
    if (!a.same_size(b) || !a.same_size(matte)) throw UsageError("masked_rmse: the images must have one size");
    // Two passes in double: the mean difference (the offset an orthographic view cannot see),
    // then the spread about it (or about 0 when not aligned).
    double sum = 0;
    std::size_t n = 0;
    for (std::size_t i = 0; i < a.pixel_count(); ++i)
        if (matte.data()[i] >= 0.5f) {
            sum += double(a.data()[i]) - double(b.data()[i]);
            ++n;
        }
    if (!n) return 0.0;
    const double offset = aligned ? sum / double(n) : 0.0;
    double s = 0;
    for (std::size_t i = 0; i < a.pixel_count(); ++i)
        if (matte.data()[i] >= 0.5f) {
            const double d = double(a.data()[i]) - double(b.data()[i]) - offset;
            s += d * d;
        }
    return std::sqrt(s / double(n));
}

DepthSettings best_depth_settings(const Image& picture, const Image& matte, const Image& truth, DepthSettings start, int rounds,
                                  double* rmse, float multiplier_scale) {
    auto error = [&](const DepthSettings& d) { return masked_rmse(estimate_depth(picture, &matte, d).depth, truth, matte, true); };
    DepthSettings best = start;
    double best_e = error(best);
    // Each parameter in turn over a range of values around the paper's, keeping any improvement.
    // The ranges reach well past the paper's Table 2 (sigma_s 1.3-2.2 %, sigma_i 12.5-65.8 %,
    // multiplier 0.21-0.27): a mesh can be much deeper than the paper's scene was.
    const std::vector<float> spatial{0.6f, 0.9f, 1.2f, 1.5f, 2.0f, 2.6f, 3.4f, 4.5f, 6.0f};
    const std::vector<float> intensity{6.0f, 10.0f, 16.8f, 25.0f, 35.0f, 50.0f, 70.0f, 100.0f};
    std::vector<float> multiplier{0.12f, 0.17f, 0.22f, 0.27f, 0.35f, 0.45f, 0.6f, 0.8f, 1.0f, 1.3f, 1.7f, 2.2f};
    if (multiplier_scale != 1.0f)
        for (float& m : multiplier) m *= multiplier_scale;
    const std::vector<int> reshape{0, 1, 2, 3};
    const std::vector<float> boundary{1.0f, 3.0f, 6.0f, 10.0f, 15.0f, 22.0f};
    // Tries each value of one parameter on top of the best so far, keeping any improvement.
    auto sweep = [&](const auto& values, auto set) {
        for (const auto v : values) {
            DepthSettings d = best;
            set(d, v);
            if (d == best) continue;
            if (const double e = error(d); e < best_e) {
                best_e = e;
                best = d;
            }
        }
    };
    for (int r = 0; r < std::max(1, rounds); ++r) {
        const DepthSettings before = best;
        sweep(spatial, [](DepthSettings& d, float v) { d.sigma_spatial_pct = v; });
        sweep(intensity, [](DepthSettings& d, float v) { d.sigma_intensity_pct = v; });
        sweep(multiplier, [](DepthSettings& d, float v) { d.multiplier = v; });
        sweep(reshape, [](DepthSettings& d, int v) { d.reshape = v; });
        sweep(boundary, [](DepthSettings& d, float v) { d.boundary_pct = v; });
        if (best == before) break;  // a fixed point
    }
    if (rmse) *rmse = best_e;
    return best;
}

namespace {

// The document of the fur grown on the mesh's picture: one fill layer over the mesh's matte, the
// view's light; fixed colours (the paper's: the same for every material) or the picture's,
// calibrated (EvaluationColours).
Document fur_document(const MeshPicture& pic, const EvaluationOptions& o, float length, std::uint64_t render_seed, EvaluationColours colours) {
    Document doc;
    doc.photo = encode_embedded_image(encode_exr({{"R", &pic.colour, 0, SampleType::Float}, {"G", &pic.colour, 1, SampleType::Float},
                                                  {"B", &pic.colour, 2, SampleType::Float}, {"A", &pic.colour, 3, SampleType::Float}}),
                                      ".exr");
    Layer l = new_layer(pic.colour.width(), pic.colour.height(), LayerMode::Fill);
    l.name = "Fur";
    l.matte = embed_plane(pic.matte, PlaneFormat::Png16);
    l.defaults.length = length;
    l.defaults.density = o.density;
    l.defaults.photo_colour = colours == EvaluationColours::Photo ? 1.0f : 0.0f;
    l.defaults.clump_size = std::max(2.0f, 0.5f * length);
    l.shading_model = o.model;
    doc.layers.push_back(l);
    doc.lights.mode = LightMode::Manual;
    doc.lights.calibrate = colours == EvaluationColours::Photo;
    DirectionalLight light;
    light.direction = {o.view.light[0], o.view.light[1], o.view.light[2]};
    doc.lights.manual.push_back(light);
    doc.render.samples_per_pixel = o.samples_per_pixel;
    doc.render.seed = render_seed;
    return doc;
}

// The fur rendered over the picture on `depth` (the mesh's truth or a recovered one). With
// `counts`, each cell grows as many hairs as on that surface (the truth's): the same fur, its
// roots where the truth's are, its shape from `depth`.
RenderResult render_fur(const Document& doc, const Image& depth, const Surface* counts) {
    Scene s = load_scene(Document(doc), "evaluation");
    s.depth.depth = depth;
    LightRig rig = scene_lights(s);
    GroomOptions go;
    go.count_surface = counts;
    Groom g = grow_scene(s, go, &rig);
    RenderOptions ro = scene_render_options(s);
    return render_scene(s, g, rig, ro, doc.lights.calibrate);
}

// `depth` smoothed with a Gaussian of `sigma` pixels within the matte (normalised convolution:
// the 0 outside does not pull the silhouette down), 0 outside as before.
Image smoothed_within(const Image& depth, const Image& matte, float sigma) {
    const int w = depth.width(), h = depth.height();
    cv::Mat num(h, w, CV_32F), den(h, w, CV_32F);
    for (int y = 0; y < h; ++y)
        for (int x = 0; x < w; ++x) {
            const float m = matte.at(x, y) >= 0.5f ? 1.0f : 0.0f;
            num.at<float>(y, x) = m * depth.at(x, y);
            den.at<float>(y, x) = m;
        }
    cv::GaussianBlur(num, num, cv::Size(), sigma, sigma, cv::BORDER_CONSTANT);
    cv::GaussianBlur(den, den, cv::Size(), sigma, sigma, cv::BORDER_CONSTANT);
    Image out(w, h, 1, 0.0f);
    for (int y = 0; y < h; ++y)
        for (int x = 0; x < w; ++x)
            if (matte.at(x, y) >= 0.5f && den.at<float>(y, x) > 0.0f) out.at(x, y) = num.at<float>(y, x) / den.at<float>(y, x);
    return out;
}

void write_outputs(const std::string& dir, const std::string& name, const Image& png) {
    if (dir.empty()) return;
    write_png((std::filesystem::path(dir) / (name + ".png")).string(), png);
}

}  // namespace

const char* to_string(EvaluationColours c) { return c == EvaluationColours::Fixed ? "fixed" : "photo"; }

std::vector<EvaluationRow> evaluate_mesh(const Mesh& mesh, const EvaluationOptions& o) {
    if (o.materials.empty()) throw UsageError("evaluate: no materials");
    if (o.colours.empty()) throw UsageError("evaluate: no colour mode");
    if (!o.out_dir.empty()) {
        std::error_code ec;
        std::filesystem::create_directories(o.out_dir, ec);
        if (!std::filesystem::is_directory(o.out_dir)) throw ProcessingError(o.out_dir + ": cannot create the output folder");
    }
    const float short_len = std::max(1.0f, 0.01f * o.short_length_pct * float(o.view.size));
    const std::vector<std::pair<std::string, float>> lengths{{"short", short_len}, {"long", short_len * o.long_factor}};
    std::vector<EvaluationRow> rows;
    for (const Material m : o.materials) {
        const MeshPicture pic = render_mesh(mesh, m, o.view);
        const std::string material = to_string(m);
        write_outputs(o.out_dir, material + "_picture", pic.colour);
        if (!o.out_dir.empty()) write_exr_plane((std::filesystem::path(o.out_dir) / (material + "_depth_truth.exr")).string(), pic.depth, "Z");
        DepthSettings same = paper_same_settings();
        same.suppress_highlights = o.suppress_highlights;
        same.highlights.method = o.highlight_method;
        const DepthSettings best =
            best_depth_settings(pic.colour, pic.matte, pic.depth, same, o.search_rounds, nullptr, std::min(1.0f, o.view.relief));
        const Surface truth_surface(pic.depth);
        // The interior: 1 from interior_pct of the side inside the silhouette (boundary_falloff is
        // exactly 1 there and below 1 nearer the edge).
        Image interior = boundary_falloff(pic.matte, std::max(1.0f, 0.01f * o.interior_pct * float(o.view.size)));
        for (std::size_t i = 0; i < interior.pixel_count(); ++i) interior.data()[i] = interior.data()[i] >= 1.0f ? 1.0f : 0.0f;
        // The depths recovered with the same and the best settings (the colour modes share them).
        struct Recovered {
            std::string setting;
            DepthSettings settings;
            Image depth;
            double rmse;
        };
        std::vector<Recovered> recovered;
        for (const auto& [setting, depth_settings] : {std::pair{std::string("same"), same}, std::pair{std::string("best"), best}}) {
            Image d = estimate_depth(pic.colour, &pic.matte, depth_settings).depth;
            if (!o.out_dir.empty())
                write_exr_plane((std::filesystem::path(o.out_dir) / (material + "_depth_" + setting + ".exr")).string(), d, "Z");
            const double rmse = masked_rmse(d, pic.depth, pic.matte, true);
            recovered.push_back({setting, depth_settings, std::move(d), rmse});
        }
        for (const EvaluationColours cm : o.colours) {
            // The pictures' names: the material's, and the colour mode's when there are two.
            const std::string mat = o.colours.size() > 1 ? material + "_" + to_string(cm) : material;
            // The fur on the truth, once per length; and again with other render samples: what two
            // renders of one and the same fur differ by (the floor no recovered depth can go under).
            std::vector<RenderResult> truth;
            for (const auto& [fur, length] : lengths) {
                const Document doc = fur_document(pic, o, length, 1, cm);
                truth.push_back(render_fur(doc, pic.depth, nullptr));
                write_outputs(o.out_dir, mat + "_" + fur + "_fur_truth", truth.back().composite);
            }
            auto compare = [&](const std::string& setting, const std::string& fur, const RenderResult& ref, const RenderResult& test,
                               const DepthSettings& depth_settings, double rmse, const std::string& ruler = {}, const std::string& tag = {}) {
                Image mask(ref.fur.width(), ref.fur.height(), 1, 0.0f), inner = mask;
                for (std::size_t i = 0; i < mask.pixel_count(); ++i) {
                    mask.data()[i] = ref.fur.data()[4 * i + 3] >= 0.5f || test.fur.data()[4 * i + 3] >= 0.5f ? 1.0f : 0.0f;
                    inner.data()[i] = mask.data()[i] * interior.data()[i];
                }
                FlipOptions fo;
                fo.pixels_per_degree = o.pixels_per_degree;
                const Image flip = flip_map(ref.composite, test.composite, fo);
                const MapSummary f = summarize_map(flip, &mask), s = summarize_map(ssim_map(ref.composite, test.composite), &mask);
                const MapSummary fi = summarize_map(flip, &inner);
                EvaluationRow row;
                row.material = m;
                row.colours = cm;
                row.setting = setting;
                row.fur = fur;
                row.depth = depth_settings;
                row.depth_rmse = rmse;
                row.fur_pixels = f.pixels;
                row.flip_mean = f.mean;
                row.flip_over_0_05 = f.over_0_05;
                row.flip_over_0_1 = f.over_0_1;
                row.flip_over_0_25 = f.over_0_25;
                row.ssim = s.mean;
                row.ruler = ruler;
                row.interior_pixels = fi.pixels;
                row.interior_flip_mean = fi.mean;
                row.interior_flip_over_0_1 = fi.over_0_1;
                rows.push_back(row);
                const std::string base = mat + "_" + setting + (tag.empty() ? "" : "_" + tag) + "_" + fur;
                write_outputs(o.out_dir, base + "_fur", test.composite);
                write_outputs(o.out_dir, base + "_flip", difference_picture(flip));
            };
            for (const Recovered& rec : recovered)
                for (std::size_t k = 0; k < lengths.size(); ++k)
                    compare(rec.setting, lengths[k].first, truth[k],
                            render_fur(fur_document(pic, o, lengths[k].second, 1, cm), rec.depth, &truth_surface), rec.settings, rec.rmse);
            if (o.repeat_floor)
                for (std::size_t k = 0; k < lengths.size(); ++k)
                    compare("repeat", lengths[k].first, truth[k], render_fur(fur_document(pic, o, lengths[k].second, 2, cm), pic.depth, nullptr), {}, 0.0);
            if (o.ruler) {
                // The truth's depth made wrong by known amounts, grown and rendered as the recovered
                // depths are (the truth's hair counts, the same render seed): what each amount costs.
                Image x09 = pic.depth, x075 = pic.depth;
                for (std::size_t i = 0; i < x09.pixel_count(); ++i) {
                    x09.data()[i] *= 0.9f;
                    x075.data()[i] *= 0.75f;
                }
                const std::vector<std::tuple<std::string, std::string, Image>> rulers{
                    {"depth x 0.9", "x0.9", std::move(x09)},
                    {"depth x 0.75", "x0.75", std::move(x075)},
                    {"depth smoothed 1 %", "smoothed", smoothed_within(pic.depth, pic.matte, 0.01f * float(o.view.size))}};
                for (const auto& [what, tag, depth] : rulers) {
                    const double rmse = masked_rmse(depth, pic.depth, pic.matte, true);
                    for (std::size_t k = 0; k < lengths.size(); ++k)
                        compare("ruler", lengths[k].first, truth[k], render_fur(fur_document(pic, o, lengths[k].second, 1, cm), depth, &truth_surface), {},
                                rmse, what, tag);
                }
            }
        }
    }
    return rows;
}

}  // namespace pelt
