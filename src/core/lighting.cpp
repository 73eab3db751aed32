// Lights from the photo's background (Khan et al. 2006, as the fur paper uses them), median cut
// (Debevec 2005) or variance-minimising cuts (Viriyothai and Debevec 2009), and manual lights.
// See pelt/lighting.hpp for the conventions and docs/lighting.md for the figures.
#include "pelt/lighting.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <numeric>
#include <string>
#include <vector>

#include "pelt/error.hpp"
#include "pelt/parallel.hpp"

namespace pelt {
namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr int kMaxLights = 4096;

std::string num(double v) {
    std::string s = std::to_string(v);
    // "8.000000" -> "8"
    if (s.find('.') != std::string::npos) {
        while (!s.empty() && s.back() == '0') s.pop_back();
        if (!s.empty() && s.back() == '.') s.pop_back();
    }
    return s;
}

inline float clean(float v) { return std::isfinite(v) && v > 0.0f ? v : 0.0f; }

inline double lum(double r, double g, double b) { return 0.2126 * r + 0.7152 * g + 0.0722 * b; }

// Radiance (non-negative, finite) of one environment pixel.
inline void env_rgb(const Image& env, int x, int y, double& r, double& g, double& b) {
    const float* p = env.row(y) + std::size_t(x) * std::size_t(env.channels());
    if (env.channels() < 3) {
        r = g = b = clean(p[0]);
    } else {
        r = clean(p[0]);
        g = clean(p[1]);
        b = clean(p[2]);
    }
}

void check_environment(const Image& env, const char* who) {
    if (env.empty()) throw UsageError(std::string(who) + ": the environment map is empty");
    const int c = env.channels();
    if (c != 1 && c != 3 && c != 4)
        throw UsageError(std::string(who) + ": the environment map needs 1, 3 or 4 channels, got " +
                         std::to_string(c));
}

// Exact solid angle of one pixel of lat-long row y (of H rows, W columns).
inline double pixel_solid_angle(int y, int W, int H) {
    const double t0 = kPi * double(y) / H, t1 = kPi * double(y + 1) / H;
    return (2.0 * kPi / W) * (std::cos(t0) - std::cos(t1));
}

inline P3 direction_of(double theta, double phi) {
    const double st = std::sin(theta);
    return normalize(P3{float(st * std::sin(phi)), float(-std::cos(theta)), float(-st * std::cos(phi))});
}

// Summed-area table (double) of a W x H plane: S[(y) (W + 1) + x] = sum over [0, x) x [0, y).
struct Sat {
    int W = 0, H = 0;
    std::vector<double> s;
    Sat(int w, int h, const std::vector<double>& v) : W(w), H(h), s(std::size_t(w + 1) * std::size_t(h + 1), 0.0) {
        for (int y = 0; y < H; ++y) {
            double row = 0;
            for (int x = 0; x < W; ++x) {
                row += v[std::size_t(y) * W + x];
                s[std::size_t(y + 1) * (W + 1) + x + 1] = s[std::size_t(y) * (W + 1) + x + 1] + row;
            }
        }
    }
    double sum(int x0, int y0, int x1, int y1) const {
        const std::size_t w = std::size_t(W + 1);
        return s[std::size_t(y1) * w + x1] - s[std::size_t(y0) * w + x1] - s[std::size_t(y1) * w + x0] +
               s[std::size_t(y0) * w + x0];
    }
};

struct Region {
    int x0, y0, x1, y1;  // half-open pixel rectangle
};

struct Cutter {
    int W, H;
    CutRule rule;
    Sat e, ep, epp, et, ett;  // energy (luminance x solid angle) and its first/second moments in phi, theta

    static std::vector<double> moment(const std::vector<double>& w, int W, int H, int axis, int power) {
        std::vector<double> m(w.size());
        for (int y = 0; y < H; ++y)
            for (int x = 0; x < W; ++x) {
                const double c = axis == 0 ? (2.0 * kPi * (x + 0.5) / W - kPi) : kPi * (y + 0.5) / H;
                m[std::size_t(y) * W + x] = w[std::size_t(y) * W + x] * (power == 1 ? c : c * c);
            }
        return m;
    }

    Cutter(int w, int h, CutRule r, const std::vector<double>& energy)
        : W(w), H(h), rule(r), e(w, h, energy),
          ep(r == CutRule::Variance ? Sat(w, h, moment(energy, w, h, 0, 1)) : Sat(0, 0, {})),
          epp(r == CutRule::Variance ? Sat(w, h, moment(energy, w, h, 0, 2)) : Sat(0, 0, {})),
          et(r == CutRule::Variance ? Sat(w, h, moment(energy, w, h, 1, 1)) : Sat(0, 0, {})),
          ett(r == CutRule::Variance ? Sat(w, h, moment(energy, w, h, 1, 2)) : Sat(0, 0, {})) {}

    double energy(const Region& g) const { return e.sum(g.x0, g.y0, g.x1, g.y1); }
    static bool splittable(const Region& g) { return g.x1 - g.x0 >= 2 || g.y1 - g.y0 >= 2; }

    // Width on the sphere (radians of arc at the middle row) against height (radians of polar angle).
    bool longest_is_x(const Region& g) const {
        const double mid = kPi * 0.5 * double(g.y0 + g.y1) / H;
        const double wx = double(g.x1 - g.x0) * (2.0 * kPi / W) * std::sin(mid);
        const double wy = double(g.y1 - g.y0) * (kPi / H);
        const bool can_x = g.x1 - g.x0 >= 2, can_y = g.y1 - g.y0 >= 2;
        if (can_x && can_y) return wx >= wy;
        return can_x;
    }

    // Luminance-weighted angular variance of a rectangle (x spread scaled by s = sin theta).
    double variance(int x0, int y0, int x1, int y1, double s2) const {
        const double w = e.sum(x0, y0, x1, y1);
        if (!(w > 0)) return 0.0;
        const double p = ep.sum(x0, y0, x1, y1), pp = epp.sum(x0, y0, x1, y1);
        const double t = et.sum(x0, y0, x1, y1), tt = ett.sum(x0, y0, x1, y1);
        return std::max(0.0, s2 * (pp - p * p / w)) + std::max(0.0, tt - t * t / w);
    }

    // How much splitting g into a and b lowers the variance (x spread scaled at g's middle row).
    double variance_gain(const Region& g, const Region& a, const Region& b) const {
        const double mid = kPi * 0.5 * double(g.y0 + g.y1) / H;
        const double s2 = std::sin(mid) * std::sin(mid);
        return variance(g.x0, g.y0, g.x1, g.y1, s2) - variance(a.x0, a.y0, a.x1, a.y1, s2) -
               variance(b.x0, b.y0, b.x1, b.y1, s2);
    }

    // Splits g in two (g must be splittable).
    std::pair<Region, Region> split(const Region& g) const {
        const double total = energy(g);
        const bool along_x = longest_is_x(g);
        auto geometric = [&](bool ax) {
            if (ax) {
                const int c = (g.x0 + g.x1) / 2;
                return std::pair<Region, Region>{{g.x0, g.y0, c, g.y1}, {c, g.y0, g.x1, g.y1}};
            }
            const int c = (g.y0 + g.y1) / 2;
            return std::pair<Region, Region>{{g.x0, g.y0, g.x1, c}, {g.x0, c, g.x1, g.y1}};
        };
        if (!(total > 0)) return geometric(along_x);

        if (rule == CutRule::Median) {
            // The cut where the first part's energy comes closest to half (the first such cut on ties).
            int best = -1;
            double best_d = 0;
            const int lo = along_x ? g.x0 : g.y0, hi = along_x ? g.x1 : g.y1;
            for (int c = lo + 1; c < hi; ++c) {
                const double part = along_x ? e.sum(g.x0, g.y0, c, g.y1) : e.sum(g.x0, g.y0, g.x1, c);
                const double d = std::abs(part - 0.5 * total);
                if (best < 0 || d < best_d) {
                    best = c;
                    best_d = d;
                }
                if (part >= 0.5 * total) break;  // the parts only grow from here
            }
            if (along_x) return {{g.x0, g.y0, best, g.y1}, {best, g.y0, g.x1, g.y1}};
            return {{g.x0, g.y0, g.x1, best}, {g.x0, best, g.x1, g.y1}};
        }

        // Variance: every cut along both axes; the smallest summed variance wins (x first on ties).
        const double mid = kPi * 0.5 * double(g.y0 + g.y1) / H;
        const double s2 = std::sin(mid) * std::sin(mid);
        int best_c = -1;
        bool best_x = true;
        double best_v = 0;
        for (int c = g.x0 + 1; c < g.x1; ++c) {
            const double v = variance(g.x0, g.y0, c, g.y1, s2) + variance(c, g.y0, g.x1, g.y1, s2);
            if (best_c < 0 || v < best_v) {
                best_c = c;
                best_x = true;
                best_v = v;
            }
        }
        for (int c = g.y0 + 1; c < g.y1; ++c) {
            const double v = variance(g.x0, g.y0, g.x1, c, s2) + variance(g.x0, c, g.x1, g.y1, s2);
            if (best_c < 0 || v < best_v) {
                best_c = c;
                best_x = false;
                best_v = v;
            }
        }
        if (best_x) return {{g.x0, g.y0, best_c, g.y1}, {best_c, g.y0, g.x1, g.y1}};
        return {{g.x0, g.y0, g.x1, best_c}, {g.x0, best_c, g.x1, g.y1}};
    }
};

void require(bool ok, const std::string& what) {
    if (!ok) throw UsageError(what);
}

void check_count(int count, const char* who) {
    require(count >= 1 && count <= kMaxLights, std::string(who) + ": the number of lights must be in 1.." +
                                                   std::to_string(kMaxLights) + ", got " + std::to_string(count));
}

// Push-pull fill of a W x H plane of (sum r, sum g, sum b) and weights: pixels with weight > 0 hold
// sum / weight; the others are interpolated from a pyramid of coarser averages.
std::vector<float> push_pull_impl(int W, int H, std::vector<double> sum, std::vector<double> weight) {
    struct Level {
        int w, h;
        std::vector<double> sum, weight;
        std::vector<float> value;
    };
    std::vector<Level> levels;
    levels.push_back({W, H, std::move(sum), std::move(weight), {}});
    while (levels.back().w > 1 || levels.back().h > 1) {
        const Level& f = levels.back();
        Level c{(f.w + 1) / 2, (f.h + 1) / 2, {}, {}, {}};
        c.sum.assign(std::size_t(c.w) * c.h * 3, 0.0);
        c.weight.assign(std::size_t(c.w) * c.h, 0.0);
        for (int y = 0; y < f.h; ++y)
            for (int x = 0; x < f.w; ++x) {
                const std::size_t i = std::size_t(y) * f.w + x, j = std::size_t(y / 2) * c.w + x / 2;
                c.weight[j] += f.weight[i];
                for (int k = 0; k < 3; ++k) c.sum[3 * j + k] += f.sum[3 * i + k];
            }
        levels.push_back(std::move(c));
    }
    for (int l = int(levels.size()) - 1; l >= 0; --l) {
        Level& f = levels[std::size_t(l)];
        f.value.assign(std::size_t(f.w) * f.h * 3, 0.0f);
        const Level* c = l + 1 < int(levels.size()) ? &levels[std::size_t(l) + 1] : nullptr;
        for (int y = 0; y < f.h; ++y)
            for (int x = 0; x < f.w; ++x) {
                const std::size_t i = std::size_t(y) * f.w + x;
                if (f.weight[i] > 0) {
                    for (int k = 0; k < 3; ++k) f.value[3 * i + k] = float(f.sum[3 * i + k] / f.weight[i]);
                } else if (c) {
                    // Bilinear from the coarser level (its pixel centres at (x + 0.5) / 2 - 0.5).
                    const double cx = std::clamp((x + 0.5) * 0.5 - 0.5, 0.0, double(c->w - 1));
                    const double cy = std::clamp((y + 0.5) * 0.5 - 0.5, 0.0, double(c->h - 1));
                    const int ix = std::min(int(cx), c->w - 1), iy = std::min(int(cy), c->h - 1);
                    const int jx = std::min(ix + 1, c->w - 1), jy = std::min(iy + 1, c->h - 1);
                    const double fx = cx - ix, fy = cy - iy;
                    for (int k = 0; k < 3; ++k) {
                        auto v = [&](int xx, int yy) { return double(c->value[3 * (std::size_t(yy) * c->w + xx) + k]); };
                        const double top = v(ix, iy) * (1 - fx) + v(jx, iy) * fx;
                        const double bot = v(ix, jy) * (1 - fx) + v(jx, jy) * fx;
                        f.value[3 * i + k] = float(top * (1 - fy) + bot * fy);
                    }
                }
            }
        if (c) levels.pop_back();  // the coarser level is no longer needed
    }
    return std::move(levels.front().value);
}

}  // namespace

std::vector<float> push_pull_fill(int W, int H, std::vector<double> sum, std::vector<double> weight) {
    return push_pull_impl(W, H, std::move(sum), std::move(weight));
}

Rgb rig_energy(const LightRig& rig) {
    double r = 0, g = 0, b = 0;
    for (const Light& l : rig.lights) {
        r += l.colour.r;
        g += l.colour.g;
        b += l.colour.b;
    }
    const double a = 4.0 * kPi;
    return {float(r + a * rig.ambient.r), float(g + a * rig.ambient.g), float(b + a * rig.ambient.b)};
}

void EnvironmentOptions::validate() const {
    require(width >= 8 && width <= 8192 && width % 4 == 0,
            "environment map: width must be a multiple of 4 in 8..8192, got " + std::to_string(width));
    require(std::isfinite(fov_x_deg) && fov_x_deg > 0.0f && fov_x_deg <= 180.0f,
            "environment map: horizontal field of view must be in (0, 180] degrees, got " + num(fov_x_deg));
    require(std::isfinite(fov_y_deg) && fov_y_deg > 0.0f && fov_y_deg <= 180.0f,
            "environment map: vertical field of view must be in (0, 180] degrees, got " + num(fov_y_deg));
}

void AutoLightOptions::validate() const {
    check_count(count, "automatic lights");
    require(std::isfinite(gain) && gain >= 0.0f, "automatic lights: gain must be finite and >= 0, got " + num(gain));
    require(std::isfinite(ambient_fraction) && ambient_fraction >= 0.0f && ambient_fraction <= 1.0f,
            "automatic lights: ambient fraction must be in [0, 1], got " + num(ambient_fraction));
    environment.validate();
}

P3 latlong_direction(float u, float v) {
    return direction_of(kPi * double(v), 2.0 * kPi * double(u) - kPi);
}

P3 photo_direction(int photo_width, int photo_height, float x, float y, const EnvironmentOptions& options) {
    options.validate();
    require(photo_width > 0 && photo_height > 0, "photo direction: the photo size must be positive");
    const double phi = (double(x) / photo_width - 0.5) * double(options.fov_x_deg) * kPi / 180.0;
    const double theta = 0.5 * kPi + (double(y) / photo_height - 0.5) * double(options.fov_y_deg) * kPi / 180.0;
    return direction_of(theta, phi);
}

Image background_from_mattes(const std::vector<const Image*>& mattes) {
    require(!mattes.empty() && mattes.front(), "background from mattes: no matte given");
    const Image& first = *mattes.front();
    for (const Image* m : mattes) {
        require(m != nullptr, "background from mattes: a matte is missing");
        require(m->channels() == 1, "background from mattes: mattes need 1 channel");
        require(m->same_size(first), "background from mattes: the mattes differ in size");
    }
    Image bg(first.width(), first.height(), 1, 1.0f);
    for (const Image* m : mattes)
        for (std::size_t i = 0; i < bg.pixel_count(); ++i)
            if (m->data()[i] >= 0.5f) bg.data()[i] = 0.0f;
    return bg;
}

Image background_environment(const Image& photo, const Image* background, const EnvironmentOptions& options) {
    options.validate();
    require(!photo.empty(), "background environment: the photo is empty");
    require(photo.channels() >= 1 && photo.channels() <= 4, "background environment: the photo needs 1 to 4 channels");
    if (background) {
        require(background->channels() == 1, "background environment: the background matte needs 1 channel, got " +
                                                  std::to_string(background->channels()));
        require(background->same_size(photo), "background environment: the background matte is " +
                                                  std::to_string(background->width()) + "x" +
                                                  std::to_string(background->height()) + ", the photo " +
                                                  std::to_string(photo.width()) + "x" + std::to_string(photo.height()));
    }
    const int W = options.width, H = W / 2, Wf = W / 2;  // the half the photo covers: Wf x H
    const int PW = photo.width(), PH = photo.height(), C = photo.channels();

    // Photo column -> photo-half column, photo row -> map row (box filter: each photo pixel lands
    // in the map pixel that holds its centre's direction).
    const double fx = double(options.fov_x_deg) * kPi / 180.0, fy = double(options.fov_y_deg) * kPi / 180.0;
    std::vector<int> colmap(static_cast<std::size_t>(PW)), rowmap(static_cast<std::size_t>(PH));
    for (int x = 0; x < PW; ++x) {
        const double phi = ((x + 0.5) / PW - 0.5) * fx;
        colmap[std::size_t(x)] = std::clamp(int(std::floor((phi + 0.5 * kPi) / kPi * Wf)), 0, Wf - 1);
    }
    for (int y = 0; y < PH; ++y) {
        const double theta = 0.5 * kPi + ((y + 0.5) / PH - 0.5) * fy;
        rowmap[std::size_t(y)] = std::clamp(int(std::floor(theta / kPi * H)), 0, H - 1);
    }
    // The photo rows of each map row (rowmap is non-decreasing).
    std::vector<int> row_begin(static_cast<std::size_t>(H), 0), row_end(static_cast<std::size_t>(H), 0);
    for (int y = 0; y < PH; ++y) {
        const int r = rowmap[std::size_t(y)];
        if (row_end[std::size_t(r)] == row_begin[std::size_t(r)]) row_begin[std::size_t(r)] = y;
        row_end[std::size_t(r)] = y + 1;
    }

    std::vector<double> sum(std::size_t(Wf) * H * 3, 0.0), weight(std::size_t(Wf) * H, 0.0);
    parallel_ranges(std::size_t(H), 4, [&](std::size_t rb, std::size_t re, std::size_t) {
        for (int r = int(rb); r < int(re); ++r) {
            double* s = sum.data() + std::size_t(r) * Wf * 3;
            double* w = weight.data() + std::size_t(r) * Wf;
            for (int y = row_begin[std::size_t(r)]; y < row_end[std::size_t(r)]; ++y) {
                const float* p = photo.row(y);
                const float* m = background ? background->row(y) : nullptr;
                for (int x = 0; x < PW; ++x, p += C) {
                    if (m && !(m[x] >= 0.5f)) continue;
                    float a = 1.0f, cr, cg, cb;
                    if (C >= 3) {
                        cr = clean(p[0]);
                        cg = clean(p[1]);
                        cb = clean(p[2]);
                        if (C == 4) a = std::isfinite(p[3]) ? std::clamp(p[3], 0.0f, 1.0f) : 0.0f;
                    } else {
                        cr = cg = cb = clean(p[0]);
                        if (C == 2) a = std::isfinite(p[1]) ? std::clamp(p[1], 0.0f, 1.0f) : 0.0f;
                    }
                    if (!(a > 0.0f)) continue;
                    // Colour is premultiplied when there is alpha: summed colour over summed alpha is
                    // the un-premultiplied mean.
                    const int c = colmap[std::size_t(x)];
                    s[3 * c] += cr;
                    s[3 * c + 1] += cg;
                    s[3 * c + 2] += cb;
                    w[c] += a;
                }
            }
        }
    });

    const std::vector<float> front = push_pull_impl(Wf, H, std::move(sum), std::move(weight));

    // The whole map: the photo half in the middle, mirrored (z -> -z, phi -> +-pi - phi) at the sides.
    Image env(W, H, 3);
    const int q = W / 4;
    for (int y = 0; y < H; ++y) {
        float* out = env.row(y);
        for (int j = 0; j < W; ++j) {
            const int k = j < q ? q - 1 - j : (j < 3 * q ? j - q : 5 * q - 1 - j);
            const float* v = front.data() + 3 * (std::size_t(y) * Wf + k);
            out[3 * j] = v[0];
            out[3 * j + 1] = v[1];
            out[3 * j + 2] = v[2];
        }
    }
    return env;
}

Rgb environment_integral(const Image& environment) {
    check_environment(environment, "environment integral");
    const int W = environment.width(), H = environment.height();
    double tr = 0, tg = 0, tb = 0;
    for (int y = 0; y < H; ++y) {
        const double dw = pixel_solid_angle(y, W, H);
        double sr = 0, sg = 0, sb = 0;
        for (int x = 0; x < W; ++x) {
            double r, g, b;
            env_rgb(environment, x, y, r, g, b);
            sr += r;
            sg += g;
            sb += b;
        }
        tr += sr * dw;
        tg += sg * dw;
        tb += sb * dw;
    }
    return {float(tr), float(tg), float(tb)};
}

namespace {

// Median: level by level, every splittable region is cut while the count allows; in the last,
// partial level the most energetic regions go first.
std::vector<Region> median_regions(const Cutter& cut, int W, int H, int count) {
    std::vector<Region> regions{{0, 0, W, H}};
    while (int(regions.size()) < count) {
        std::vector<std::size_t> can;
        for (std::size_t i = 0; i < regions.size(); ++i)
            if (Cutter::splittable(regions[i])) can.push_back(i);
        if (can.empty()) break;
        const std::size_t need = std::size_t(count) - regions.size();
        std::vector<bool> chosen(regions.size(), false);
        if (need >= can.size()) {
            for (std::size_t i : can) chosen[i] = true;
        } else {
            std::vector<double> en(regions.size());
            for (std::size_t i : can) en[i] = cut.energy(regions[i]);
            std::stable_sort(can.begin(), can.end(), [&](std::size_t a, std::size_t b) { return en[a] > en[b]; });
            for (std::size_t k = 0; k < need; ++k) chosen[can[k]] = true;
        }
        std::vector<Region> next;
        next.reserve(regions.size() * 2);
        for (std::size_t i = 0; i < regions.size(); ++i) {
            if (!chosen[i]) {
                next.push_back(regions[i]);
                continue;
            }
            const auto [a, b] = cut.split(regions[i]);
            next.push_back(a);
            next.push_back(b);
        }
        regions = std::move(next);
    }
    return regions;
}

// Greedy: always split the region whose best cut lowers the summed variance most (the first such
// region on ties), one cut at a time.
std::vector<Region> greedy_regions(const Cutter& cut, int W, int H, int count) {
    std::vector<Region> regions{{0, 0, W, H}};
    struct Candidate {
        Region a, b;
        double gain;
        bool ok;
    };
    auto candidate = [&](const Region& g) {
        Candidate c{g, g, 0.0, Cutter::splittable(g)};
        if (c.ok) {
            const auto [a, b] = cut.split(g);
            c.a = a;
            c.b = b;
            c.gain = cut.variance_gain(g, a, b);
        }
        return c;
    };
    std::vector<Candidate> cand{candidate(regions.front())};
    while (int(regions.size()) < count) {
        std::size_t best = regions.size();
        for (std::size_t i = 0; i < regions.size(); ++i)
            if (cand[i].ok && (best == regions.size() || cand[i].gain > cand[best].gain)) best = i;
        if (best == regions.size()) break;
        const Region a = cand[best].a, b = cand[best].b;
        regions[best] = a;
        cand[best] = candidate(a);
        regions.insert(regions.begin() + std::ptrdiff_t(best) + 1, b);
        cand.insert(cand.begin() + std::ptrdiff_t(best) + 1, candidate(b));
    }
    return regions;
}

// A region's light: its colours summed (the regions partition the map, so the colours add up to
// the integral), placed at the luminance-weighted mean of its pixels' directions (normalised; the
// lat-long centroid where that mean is near zero, the solid-angle centroid where the region is
// black). sin_phi, cos_phi: per column. *y: the summed colour's luminance, in double.
Light region_light(const Image& environment, const Region& g, const std::vector<double>& sin_phi, const std::vector<double>& cos_phi,
                   double* y) {
    const int W = environment.width(), H = environment.height();
    double cr = 0, cg = 0, cb = 0;               // colour x solid angle
    double wsum = 0, wphi = 0, wth = 0;          // luminance x solid angle, its phi and theta moments
    double vx = 0, vy = 0, vz = 0;               // luminance x solid angle x direction
    double asum = 0, ath = 0;                    // solid angle and its theta moment
    for (int y = g.y0; y < g.y1; ++y) {
        const double dw = pixel_solid_angle(y, W, H), theta = kPi * (y + 0.5) / H;
        double rr = 0, rg = 0, rb = 0, rw = 0, rphi = 0, rs = 0, rc = 0;
        for (int x = g.x0; x < g.x1; ++x) {
            double r, gg, b;
            env_rgb(environment, x, y, r, gg, b);
            rr += r;
            rg += gg;
            rb += b;
            const double l = lum(r, gg, b);
            rw += l;
            rphi += l * (2.0 * kPi * (x + 0.5) / W - kPi);
            rs += l * sin_phi[std::size_t(x)];
            rc += l * cos_phi[std::size_t(x)];
        }
        cr += rr * dw;
        cg += rg * dw;
        cb += rb * dw;
        wsum += rw * dw;
        wphi += rphi * dw;
        wth += rw * dw * theta;
        const double st = std::sin(theta), ct = std::cos(theta);
        vx += rs * dw * st;
        vy -= rw * dw * ct;
        vz -= rc * dw * st;
        asum += double(g.x1 - g.x0) * dw;
        ath += double(g.x1 - g.x0) * dw * theta;
    }
    Light light;
    const double vlen = std::sqrt(vx * vx + vy * vy + vz * vz);
    if (wsum > 0 && vlen > 1e-3 * wsum) {
        light.direction = normalize(P3{float(vx / vlen), float(vy / vlen), float(vz / vlen)});
    } else if (wsum > 0) {
        light.direction = direction_of(wth / wsum, wphi / wsum);
    } else {
        light.direction = direction_of(ath / asum, 2.0 * kPi * (0.5 * (g.x0 + g.x1)) / W - kPi);
    }
    light.colour = {float(cr), float(cg), float(cb)};
    *y = lum(cr, cg, cb);
    return light;
}

}  // namespace

LightRig median_cut(const Image& environment, int count, CutRule rule) {
    check_environment(environment, "median cut");
    check_count(count, "median cut");
    const int W = environment.width(), H = environment.height();

    // Per-pixel energy: luminance x solid angle (Debevec's cos(latitude) weighting, made exact).
    std::vector<double> energy(std::size_t(W) * H);
    for (int y = 0; y < H; ++y) {
        const double dw = pixel_solid_angle(y, W, H);
        for (int x = 0; x < W; ++x) {
            double r, g, b;
            env_rgb(environment, x, y, r, g, b);
            energy[std::size_t(y) * W + x] = lum(r, g, b) * dw;
        }
    }
    const Cutter cut(W, H, rule, energy);

    const std::vector<Region> regions = rule == CutRule::Median ? median_regions(cut, W, H, count) : greedy_regions(cut, W, H, count);

    // One light per region (region_light), the brightest first.
    struct Lit {
        Light light;
        double y;
    };
    std::vector<double> sin_phi(static_cast<std::size_t>(W)), cos_phi(static_cast<std::size_t>(W));
    for (int x = 0; x < W; ++x) {
        const double phi = 2.0 * kPi * (x + 0.5) / W - kPi;
        sin_phi[std::size_t(x)] = std::sin(phi);
        cos_phi[std::size_t(x)] = std::cos(phi);
    }
    std::vector<Lit> lit;
    lit.reserve(regions.size());
    for (const Region& g : regions) {
        Lit l;
        l.light = region_light(environment, g, sin_phi, cos_phi, &l.y);
        lit.push_back(l);
    }
    std::stable_sort(lit.begin(), lit.end(), [](const Lit& a, const Lit& b) { return a.y > b.y; });
    LightRig rig;
    rig.lights.reserve(lit.size());
    for (const Lit& l : lit) rig.lights.push_back(l.light);
    return rig;
}

LightRig estimate_lights(const Image& photo, const Image* background, const AutoLightOptions& opt) {
    opt.validate();
    const Image env = background_environment(photo, background, opt.environment);
    const LightRig cut = median_cut(env, opt.count, opt.cut);
    const Rgb total = environment_integral(env);
    const float keep = (1.0f - opt.ambient_fraction) * opt.gain;
    const double amb = double(opt.ambient_fraction) * double(opt.gain) / (4.0 * kPi);
    LightRig rig;
    for (const Light& l : cut.lights) {
        Light s = l;
        s.colour = {l.colour.r * keep, l.colour.g * keep, l.colour.b * keep};
        if (s.colour.r == 0.0f && s.colour.g == 0.0f && s.colour.b == 0.0f) continue;
        rig.lights.push_back(s);
    }
    rig.ambient = {float(total.r * amb), float(total.g * amb), float(total.b * amb)};
    // One colour: what differs between the background's directions is mostly its surfaces'
    // colours (a green hedge left, a blue wall right), not its light's; the environment as a
    // whole is the best estimate of the light's colour (the grey-world assumption, Buchsbaum
    // 1980). Lights of different hues would tint each hair by the way it turns to them: a speckle
    // of hues over the fur that its photo does not show.
    const double lt = luminance_of(total.r, total.g, total.b);
    if (opt.shared_colour && lt > 0.0)
        for (Light& l : rig.lights) {
            const double k = double(luminance_of(l.colour.r, l.colour.g, l.colour.b)) / lt;
            l.colour = {float(total.r * k), float(total.g * k), float(total.b * k)};
        }
    return rig;
}

LightRig neutral_lights(const Image& photo, const AutoLightOptions& opt) {
    opt.validate();
    const Rgb total = environment_integral(background_environment(photo, nullptr, opt.environment));
    const double y = double(luminance_of(total.r, total.g, total.b)) * double(opt.gain);
    LightRig rig;
    rig.neutral = true;
    struct Part {
        P3 d;
        double share;
    };
    const Part parts[] = {{{-0.45f, -0.6f, 0.66f}, 0.6}, {{0.6f, -0.15f, 0.78f}, 0.25}, {{0.2f, -0.7f, -0.68f}, 0.15}};
    const double keep = (1.0 - double(opt.ambient_fraction)) * y;
    for (const Part& p : parts) {
        const float len = std::sqrt(dot(p.d, p.d));
        Light l;
        l.direction = {p.d.x / len, p.d.y / len, p.d.z / len};
        const float c = float(keep * p.share);
        l.colour = {c, c, c};
        if (c > 0.0f) rig.lights.push_back(l);
    }
    const float a = float(double(opt.ambient_fraction) * y / (4.0 * kPi));
    rig.ambient = {a, a, a};
    return rig;
}

LightRig photo_lights(const LightRig& rig) {
    LightRig out;
    out.ambient = rig.ambient;
    out.neutral = rig.neutral;
    for (const Light& l : rig.lights)
        if (!l.added) out.lights.push_back(l);
    return out;
}

bool has_added_lights(const LightRig& rig) {
    return std::any_of(rig.lights.begin(), rig.lights.end(), [](const Light& l) { return l.added; });
}

LightRig document_lights(const LightSettings& settings, const Image& photo, const Image* background) {
    LightRig rig;
    if (settings.mode == LightMode::Auto || settings.mode == LightMode::Both) {
        require(std::isfinite(settings.ambient) && settings.ambient >= 0.0f,
                "lights: the ambient scale must be finite and >= 0, got " + num(settings.ambient));
        AutoLightOptions opt;
        opt.count = settings.auto_count;
        opt.gain = settings.auto_gain;
        opt.shared_colour = settings.auto_shared_colour;
        std::size_t seen = 0;
        if (background)
            for (std::size_t i = 0; i < background->pixel_count(); ++i) seen += background->data()[i * std::size_t(background->channels())] >= 0.5f;
        const bool none = background && double(seen) < kMinBackgroundShare * double(background->pixel_count());
        rig = none ? neutral_lights(photo, opt) : estimate_lights(photo, background, opt);
        rig.ambient = {rig.ambient.r * settings.ambient, rig.ambient.g * settings.ambient,
                       rig.ambient.b * settings.ambient};
    }
    if (settings.mode == LightMode::Manual || settings.mode == LightMode::Both) {
        for (std::size_t i = 0; i < settings.manual.size(); ++i) {
            const DirectionalLight& m = settings.manual[i];
            const std::string which = "lights: manual light " + std::to_string(i + 1);
            const Vec3& d = m.direction;
            const double len = std::sqrt(double(d.x) * d.x + double(d.y) * d.y + double(d.z) * d.z);
            require(std::isfinite(len) && len > 1e-12, which + " has no direction (zero or not finite)");
            require(std::isfinite(m.intensity) && m.intensity >= 0.0f,
                    which + ": intensity must be finite and >= 0, got " + num(m.intensity));
            require(std::isfinite(m.colour.r) && std::isfinite(m.colour.g) && std::isfinite(m.colour.b) &&
                        m.colour.r >= 0.0f && m.colour.g >= 0.0f && m.colour.b >= 0.0f,
                    which + ": colour must be finite and >= 0");
            Light l;
            l.direction = P3{float(d.x / len), float(d.y / len), float(d.z / len)};
            const float k = float(kPi) * m.intensity;
            l.colour = {m.colour.r * k, m.colour.g * k, m.colour.b * k};
            l.added = settings.mode == LightMode::Both;
            rig.lights.push_back(l);
        }
    }
    return rig;
}

}  // namespace pelt
