// Masked bilateral filtering: a bilateral grid (Chen, Paris, Durand 2007, "Real-time edge-aware
// image processing with the bilateral grid") and an exact reference. See pelt/bilateral.hpp.
#include "pelt/bilateral.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

#include "fastmath.hpp"
#include "pelt/error.hpp"

namespace pelt {
namespace {

// Cells are half a sigma on both axes. Splatting and slicing are linear (tent) interpolations of
// variance 1/6 cell^2 each, so the Gaussian blur of the grid gets the rest: k^2 - 1/3 cells^2 with
// k = 2 cells per sigma. Half-sigma cells keep the C0 seams of trilinear slicing small enough that
// normals computed from the filtered depth do not show the grid.
constexpr float kCellsPerSigma = 2.0f;
constexpr float kBlurSigma = 1.9148542f;  // sqrt(k^2 - 1/3) for k = 2
constexpr int kBlurRadius = 6;            // ceil(3 kBlurSigma)
// No padding nodes: the blur treats nodes past the grid as zero, and a separable blur never carries
// what it spread past the edge back in, so stored padding would only cost time.
constexpr int kPad = 0;

void check_inputs(const Image& values, const Image* weights, const BilateralParams& p, const Image* confidence) {
    if (values.channels() != 1) throw UsageError("bilateral filter: values must have 1 channel");
    if (weights && (!weights->same_size(values) || weights->channels() != 1))
        throw UsageError("bilateral filter: weights must be a 1-channel image of the values' size");
    if (confidence && (!confidence->same_size(values) || confidence->channels() != 1))
        throw UsageError("bilateral filter: confidence must be a 1-channel image of the values' size");
    if (!(p.sigma_spatial > 0.0f) || !std::isfinite(p.sigma_spatial))
        throw UsageError("bilateral filter: spatial sigma must be a positive number");
    if (!(p.sigma_range > 0.0f) || !std::isfinite(p.sigma_range))
        throw UsageError("bilateral filter: range sigma must be a positive number");
    if (!(p.range_max > p.range_min)) throw UsageError("bilateral filter: empty value range");
}

// The grid: ny x nx x nz nodes, each holding (weighted value sum, weight sum).
struct Grid {
    int nx = 0, ny = 0, nz = 0;
    float inv_cs = 1, inv_cr = 1, rmin = 0, rmax = 1;
    std::vector<float> data;
    std::size_t plane() const { return std::size_t(nx) * nz * 2; }
    float* row(int j) { return data.data() + std::size_t(j) * plane(); }
    const float* row(int j) const { return data.data() + std::size_t(j) * plane(); }
};

// Rows of the image grouped by the grid row below them: rows [y0, y1) lie between grid rows j, j+1.
struct Band {
    int j, y0, y1;
};

std::vector<Band> make_bands(int height, float inv_cs) {
    std::vector<Band> bands;
    for (int y = 0; y < height; ++y) {
        const int j = int(std::floor(float(y) * inv_cs + float(kPad)));
        if (bands.empty() || bands.back().j != j) bands.push_back({j, y, y + 1});
        else bands.back().y1 = y + 1;
    }
    return bands;
}

struct BlurKernel {
    float w[2 * kBlurRadius + 1];
    BlurKernel() {
        double sum = 0;
        for (int i = -kBlurRadius; i <= kBlurRadius; ++i) sum += std::exp(-0.5 * i * i / (double(kBlurSigma) * kBlurSigma));
        for (int i = -kBlurRadius; i <= kBlurRadius; ++i)
            w[i + kBlurRadius] = float(std::exp(-0.5 * i * i / (double(kBlurSigma) * kBlurSigma)) / sum);
    }
};
const BlurKernel kKernel;

// 1D Gaussian blur of `n` (value, weight) pairs spaced `stride` floats apart, in place (zero outside).
inline void blur_line(float* p, int n, std::size_t stride, std::vector<float>& tmp) {
    const int R = kBlurRadius;
    tmp.assign(std::size_t(n + 2 * R) * 2, 0.0f);
    for (int i = 0; i < n; ++i) {
        tmp[std::size_t(i + R) * 2] = p[std::size_t(i) * stride];
        tmp[std::size_t(i + R) * 2 + 1] = p[std::size_t(i) * stride + 1];
    }
    for (int i = 0; i < n; ++i) {
        float a = 0, b = 0;
        const float* t = &tmp[std::size_t(i) * 2];
        for (int k = 0; k <= 2 * R; ++k) {
            a += kKernel.w[k] * t[2 * k];
            b += kKernel.w[k] * t[2 * k + 1];
        }
        p[std::size_t(i) * stride] = a;
        p[std::size_t(i) * stride + 1] = b;
    }
}

void blur_grid(Grid& g) {
    // z (innermost) and x: independent per grid row.
    parallel_ranges(std::size_t(g.ny), 4, [&](std::size_t b, std::size_t e, std::size_t) {
        std::vector<float> tmp;
        for (std::size_t j = b; j < e; ++j) {
            float* r = g.row(int(j));
            for (int i = 0; i < g.nx; ++i) blur_line(r + std::size_t(i) * g.nz * 2, g.nz, 2, tmp);
            for (int k = 0; k < g.nz; ++k) blur_line(r + std::size_t(k) * 2, g.nx, std::size_t(g.nz) * 2, tmp);
        }
    });
    // y: independent per column (i, k).
    const std::size_t columns = std::size_t(g.nx) * g.nz;
    parallel_ranges(columns, 64, [&](std::size_t b, std::size_t e, std::size_t) {
        std::vector<float> tmp;
        for (std::size_t c = b; c < e; ++c) blur_line(g.data.data() + c * 2, g.ny, g.plane(), tmp);
    });
}

struct ColumnMap {
    std::vector<int> ix;
    std::vector<float> fx;
};

ColumnMap map_columns(int width, float inv_cs) {
    ColumnMap m;
    m.ix.resize(std::size_t(width));
    m.fx.resize(std::size_t(width));
    for (int x = 0; x < width; ++x) {
        const float gx = float(x) * inv_cs + float(kPad);
        m.ix[std::size_t(x)] = int(gx);
        m.fx[std::size_t(x)] = gx - float(int(gx));
    }
    return m;
}

// Range-axis coordinates of one row of values: node index and fraction. A separate loop so the
// compiler vectorises it; the splat and slice loops that use it are gathers and scatters.
void range_coords(const Grid& g, const float* v, int w, float* clamped, int* iz, float* fz) {
    for (int x = 0; x < w; ++x) {
        const float c = fastmath::clamp(fastmath::finite_or_zero(v[x]), g.rmin, g.rmax);
        const float gz = (c - g.rmin) * g.inv_cr + float(kPad);
        const int i = int(gz);
        clamped[x] = c;
        iz[x] = i;
        fz[x] = gz - float(i);
    }
}

// Scratch rows for splatting and slicing, reused across the rows of a band.
struct RowScratch {
    std::vector<float> clamped, fz, buf;
    std::vector<int> iz;
    explicit RowScratch(int w) : clamped(std::size_t(w)), fz(std::size_t(w)), iz(std::size_t(w)) {}
};

// Consecutive pixels usually land in the same grid cells; adding them into one buffer would chain
// every pixel's read-modify-write on the previous one's. Pixel x adds into buffer x % kLanes.
constexpr int kLanes = 4;

// Splats one band's rows into grid rows j and j + 1.
void splat_band(Grid& g, const Band& band, const Image& values, const Image* weights, const ColumnMap& cols,
                RowScratch& s) {
    const int w = values.width();
    const std::size_t plane = g.plane();
    const std::size_t zstride = std::size_t(g.nz) * 2;
    float* lower = g.row(band.j);
    float* upper = g.row(band.j + 1);
    for (int y = band.y0; y < band.y1; ++y) {
        s.buf.assign(plane * kLanes, 0.0f);
        const float* m = weights ? weights->row(y) : nullptr;
        range_coords(g, values.row(y), w, s.clamped.data(), s.iz.data(), s.fz.data());
        for (int x = 0; x < w; ++x) {
            const float wt = m ? m[x] : 1.0f;
            if (!(wt > 0.0f)) continue;
            const float fz = s.fz[std::size_t(x)];
            const float val = s.clamped[std::size_t(x)] * wt;
            const float fx = cols.fx[std::size_t(x)];
            float* c0 = s.buf.data() + plane * std::size_t(x & (kLanes - 1)) +
                        std::size_t(cols.ix[std::size_t(x)]) * zstride + std::size_t(s.iz[std::size_t(x)]) * 2;
            float* c1 = c0 + zstride;
            const float w00 = (1.0f - fx) * (1.0f - fz), w01 = (1.0f - fx) * fz;
            const float w10 = fx * (1.0f - fz), w11 = fx * fz;
            c0[0] += w00 * val; c0[1] += w00 * wt;
            c0[2] += w01 * val; c0[3] += w01 * wt;
            c1[0] += w10 * val; c1[1] += w10 * wt;
            c1[2] += w11 * val; c1[3] += w11 * wt;
        }
        const float fy = float(y) * g.inv_cs + float(kPad) - float(band.j);
        const float a = 1.0f - fy;
        const float* b0 = s.buf.data();
        const float* b1 = b0 + plane;
        const float* b2 = b1 + plane;
        const float* b3 = b2 + plane;
        for (std::size_t i = 0; i < plane; ++i) {
            const float sum = (b0[i] + b1[i]) + (b2[i] + b3[i]);
            lower[i] += a * sum;
            upper[i] += fy * sum;
        }
    }
}

// Hole filling for the spatial (value-marginalised) grid: where a node has little weight, its value
// comes from coarser levels of a 2x2 pyramid (push-pull). `num`, `den` are ny x nx; returns values.
std::vector<float> push_pull(std::vector<float> num, std::vector<float> den, int nx, int ny, float full_weight) {
    const std::size_t n = std::size_t(nx) * ny;
    std::vector<float> value(n, 0.0f);
    if (nx <= 1 && ny <= 1) {
        if (den[0] > 0) value[0] = num[0] / den[0];
        return value;
    }
    const int cx = (nx + 1) / 2, cy = (ny + 1) / 2;
    std::vector<float> cnum(std::size_t(cx) * cy, 0.0f), cden(std::size_t(cx) * cy, 0.0f);
    for (int j = 0; j < ny; ++j)
        for (int i = 0; i < nx; ++i) {
            cnum[std::size_t(j / 2) * cx + i / 2] += num[std::size_t(j) * nx + i];
            cden[std::size_t(j / 2) * cx + i / 2] += den[std::size_t(j) * nx + i];
        }
    const std::vector<float> coarse = push_pull(std::move(cnum), std::move(cden), cx, cy, full_weight * 4.0f);
    const float threshold = 0.05f * full_weight;
    for (int j = 0; j < ny; ++j)
        for (int i = 0; i < nx; ++i) {
            // Bilinear look-up of the coarse level at this node's centre.
            const float u = std::clamp((float(i) + 0.5f) * 0.5f - 0.5f, 0.0f, float(cx - 1));
            const float v = std::clamp((float(j) + 0.5f) * 0.5f - 0.5f, 0.0f, float(cy - 1));
            const int i0 = int(u), j0 = int(v);
            const int i1 = std::min(i0 + 1, cx - 1), j1 = std::min(j0 + 1, cy - 1);
            const float fu = u - float(i0), fv = v - float(j0);
            const float up = (1 - fv) * ((1 - fu) * coarse[std::size_t(j0) * cx + i0] + fu * coarse[std::size_t(j0) * cx + i1]) +
                             fv * ((1 - fu) * coarse[std::size_t(j1) * cx + i0] + fu * coarse[std::size_t(j1) * cx + i1]);
            const std::size_t k = std::size_t(j) * nx + i;
            const float alpha = std::min(1.0f, den[k] / threshold);
            const float own = den[k] > 0.0f ? num[k] / den[k] : 0.0f;
            value[k] = alpha * own + (1.0f - alpha) * up;
        }
    return value;
}

}  // namespace

namespace {

// The grid filter proper. `out` (values' size, 1 channel) may be `values` itself: the slice reads
// each row's values before writing that row, and the splat is finished by then.
void grid_filter(const Image& values, const Image* weights, const BilateralParams& params,
                 const Image* confidence, const TaskControl* control, Image& out) {
    const int W = values.width(), H = values.height();
    if (values.empty()) return;

    const float cs = params.sigma_spatial / kCellsPerSigma;
    const float cr = params.sigma_range / kCellsPerSigma;
    Grid g;
    g.inv_cs = 1.0f / cs;
    g.inv_cr = 1.0f / cr;
    g.rmin = params.range_min;
    g.rmax = params.range_max;
    g.nx = int(std::floor(float(W - 1) * g.inv_cs)) + 2 * kPad + 2;  // +2: the node after the last cell
    g.ny = int(std::floor(float(H - 1) * g.inv_cs)) + 2 * kPad + 2;
    g.nz = int(std::floor((g.rmax - g.rmin) * g.inv_cr)) + 2 * kPad + 2;
    const double nodes = double(g.nx) * g.ny * g.nz;
    if (nodes > 2.0e8)
        throw UsageError("bilateral filter: the grid would need " + std::to_string(std::int64_t(nodes)) +
                         " nodes; use a larger spatial or range sigma");
    g.data.assign(std::size_t(nodes) * 2, 0.0f);

    const std::vector<Band> bands = make_bands(H, g.inv_cs);
    const ColumnMap cols = map_columns(W, g.inv_cs);

    // Splat: bands of even index touch grid rows {j, j+1} disjoint from each other, and so do odd
    // ones; two phases let the bands run in parallel without locks, and every node receives its
    // contributions in the same order whatever the thread count.
    for (int phase = 0; phase < 2; ++phase) {
        check_cancelled(control);
        std::vector<std::size_t> mine;
        for (std::size_t b = 0; b < bands.size(); ++b)
            if ((bands[b].j & 1) == phase) mine.push_back(b);
        for_each_chunk(mine.size(), [&](std::size_t c) {
            RowScratch scratch(W);
            splat_band(g, bands[mine[c]], values, weights, cols, scratch);
        });
    }
    check_cancelled(control);
    blur_grid(g);
    check_cancelled(control);

    // Regulariser: where a node has almost no weight the plain value (or the fill) takes over.
    float max_den = 0.0f;
    for (std::size_t i = 1; i < g.data.size(); i += 2) max_den = std::max(max_den, g.data[i]);
    const float eps = std::max(max_den * 1e-7f, std::numeric_limits<float>::min());

    std::vector<float> fill;
    if (confidence) {
        std::vector<float> num(std::size_t(g.nx) * g.ny, 0.0f), den(num.size(), 0.0f);
        for (int j = 0; j < g.ny; ++j) {
            const float* r = g.row(j);
            for (int i = 0; i < g.nx; ++i)
                for (int k = 0; k < g.nz; ++k) {
                    num[std::size_t(j) * g.nx + i] += r[(std::size_t(i) * g.nz + k) * 2];
                    den[std::size_t(j) * g.nx + i] += r[(std::size_t(i) * g.nz + k) * 2 + 1];
                }
        }
        fill = push_pull(std::move(num), std::move(den), g.nx, g.ny, cs * cs);
    }

    // Slice: per image row, interpolate the two grid rows around it into one (x, value) plane, then
    // read each pixel bilinearly from that plane.
    for_each_chunk(bands.size(), [&](std::size_t b) {
        const Band& band = bands[b];
        const std::size_t plane = g.plane();
        std::vector<float> p(plane);
        RowScratch rs(W);
        const float* r0 = g.row(band.j);
        const float* r1 = g.row(band.j + 1);
        for (int y = band.y0; y < band.y1; ++y) {
            const float fy = float(y) * g.inv_cs + float(kPad) - float(band.j);
            for (std::size_t i = 0; i < plane; ++i) p[i] = r0[i] + fy * (r1[i] - r0[i]);
            const float* conf = confidence ? confidence->row(y) : nullptr;
            float* o = out.row(y);
            range_coords(g, values.row(y), W, rs.clamped.data(), rs.iz.data(), rs.fz.data());
            for (int x = 0; x < W; ++x) {
                const int iz = rs.iz[std::size_t(x)];
                const float fz = rs.fz[std::size_t(x)];
                const float fx = cols.fx[std::size_t(x)];
                const int ix = cols.ix[std::size_t(x)];
                const float* c0 = &p[(std::size_t(ix) * g.nz + iz) * 2];
                const float* c1 = c0 + std::size_t(g.nz) * 2;
                const float w00 = (1.0f - fx) * (1.0f - fz), w01 = (1.0f - fx) * fz;
                const float w10 = fx * (1.0f - fz), w11 = fx * fz;
                const float num = w00 * c0[0] + w01 * c0[2] + w10 * c1[0] + w11 * c1[2];
                const float den = w00 * c0[1] + w01 * c0[3] + w10 * c1[1] + w11 * c1[3];
                if (!conf) {
                    o[x] = den > eps ? num / den : rs.clamped[std::size_t(x)];
                    continue;
                }
                const float* f0 = &fill[std::size_t(band.j) * g.nx + ix];
                const float* f1 = f0 + g.nx;
                const float f = (1 - fy) * ((1 - fx) * f0[0] + fx * f0[1]) + fy * ((1 - fx) * f1[0] + fx * f1[1]);
                const float c = std::clamp(conf[x], 0.0f, 1.0f);
                const float bil = den > eps ? num / den : f;
                o[x] = c * bil + (1.0f - c) * f;
            }
        }
    });
}

}  // namespace

Image bilateral_grid(const Image& values, const Image* weights, const BilateralParams& params,
                     const Image* confidence, const TaskControl* control) {
    check_inputs(values, weights, params, confidence);
    Image out = Image::uninitialized(values.width(), values.height(), 1);
    grid_filter(values, weights, params, confidence, control, out);
    return out;
}

Image bilateral_exact(const Image& values, const Image* weights, const BilateralParams& params,
                      const Image* confidence) {
    check_inputs(values, weights, params, confidence);
    const int W = values.width(), H = values.height();
    Image out(W, H, 1);
    const int R = int(std::ceil(3.0f * params.sigma_spatial));
    std::vector<float> ws(std::size_t(2 * R + 1));
    for (int d = -R; d <= R; ++d)
        ws[std::size_t(d + R)] = float(std::exp(-double(d) * d / (2.0 * params.sigma_spatial * params.sigma_spatial)));
    const double inv2r = 1.0 / (2.0 * double(params.sigma_range) * params.sigma_range);
    auto clampv = [&](float v) { return std::isfinite(v) ? std::clamp(v, params.range_min, params.range_max) : params.range_min; };
    parallel_ranges(std::size_t(H), 4, [&](std::size_t yb, std::size_t ye, std::size_t) {
        for (int y = int(yb); y < int(ye); ++y)
            for (int x = 0; x < W; ++x) {
                const float vp = clampv(values.at(x, y));
                double num = 0, den = 0, fnum = 0, fden = 0;
                for (int qy = std::max(0, y - R); qy <= std::min(H - 1, y + R); ++qy) {
                    const float wy = ws[std::size_t(qy - y + R)];
                    for (int qx = std::max(0, x - R); qx <= std::min(W - 1, x + R); ++qx) {
                        const float wq = weights ? weights->at(qx, qy) : 1.0f;
                        if (!(wq > 0.0f)) continue;
                        const float vq = clampv(values.at(qx, qy));
                        const double s = double(wy) * ws[std::size_t(qx - x + R)] * wq;
                        const double d = double(vp) - vq;
                        const double wr = std::exp(-d * d * inv2r);
                        num += s * wr * vq;
                        den += s * wr;
                        fnum += s * vq;
                        fden += s;
                    }
                }
                const double bil = den > 0 ? num / den : vp;
                if (confidence) {
                    const double c = std::clamp(confidence->at(x, y), 0.0f, 1.0f);
                    const double f = fden > 0 ? fnum / fden : vp;
                    out.at(x, y) = float(c * bil + (1.0 - c) * f);
                } else {
                    out.at(x, y) = float(bil);
                }
            }
    });
    return out;
}

Image bilateral_filter(const Image& values, const Image* weights, const BilateralParams& params,
                       const Image* confidence, const TaskControl* control) {
    check_inputs(values, weights, params, confidence);
    if (params.sigma_spatial < 1.5f) return bilateral_exact(values, weights, params, confidence);
    return bilateral_grid(values, weights, params, confidence, control);
}

void bilateral_filter_in_place(Image& values, const Image* weights, const BilateralParams& params,
                               const Image* confidence, const TaskControl* control) {
    check_inputs(values, weights, params, confidence);
    if (params.sigma_spatial < 1.5f) {
        values = bilateral_exact(values, weights, params, confidence);
        return;
    }
    grid_filter(values, weights, params, confidence, control, values);
}

double psnr(const Image& reference, const Image& test, float peak, const Image* mask) {
    if (!reference.same_size(test) || reference.channels() != test.channels())
        throw UsageError("psnr: images differ in size or channels");
    double se = 0;
    std::size_t n = 0;
    const int C = reference.channels();
    for (int y = 0; y < reference.height(); ++y)
        for (int x = 0; x < reference.width(); ++x) {
            if (mask && mask->at(x, y) < 0.5f) continue;
            for (int c = 0; c < C; ++c) {
                const double d = double(reference.at(x, y, c)) - test.at(x, y, c);
                se += d * d;
            }
            ++n;
        }
    if (n == 0) throw UsageError("psnr: no pixels to compare");
    const double mse = se / double(n * C);
    if (mse == 0) return std::numeric_limits<double>::infinity();
    return 10.0 * std::log10(double(peak) * peak / mse);
}

}  // namespace pelt
