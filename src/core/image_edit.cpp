#include "pelt/image_edit.hpp"

#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>

#include "pelt/image_io.hpp"

namespace pelt {

namespace {
// Squared distance from (px, py) to the segment from a to b.
float segment_distance2(float px, float py, Point2 a, Point2 b) {
    const float vx = b.x - a.x, vy = b.y - a.y, wx = px - a.x, wy = py - a.y;
    const float l2 = vx * vx + vy * vy;
    const float t = l2 > 0 ? std::clamp((wx * vx + wy * vy) / l2, 0.0f, 1.0f) : 0.0f;
    const float dx = wx - t * vx, dy = wy - t * vy;
    return dx * dx + dy * dy;
}

// The pixel rectangle [x0, x1] x [y0, y1] the points reach within `reach`, clipped to w x h;
// false when it is empty.
bool reach_box(const std::vector<Point2>& points, float reach, int w, int h, int& x0, int& y0, int& x1, int& y1) {
    float a = 1e30f, b = 1e30f, c = -1e30f, d = -1e30f;
    for (const Point2& p : points) {
        if (!std::isfinite(p.x) || !std::isfinite(p.y)) continue;
        a = std::min(a, p.x);
        b = std::min(b, p.y);
        c = std::max(c, p.x);
        d = std::max(d, p.y);
    }
    if (a > c) return false;
    x0 = int(std::max(0.0f, std::floor(a - reach - 1)));
    y0 = int(std::max(0.0f, std::floor(b - reach - 1)));
    x1 = int(std::min(float(w - 1), std::ceil(c + reach + 1)));
    y1 = int(std::min(float(h - 1), std::ceil(d + reach + 1)));
    return x0 <= x1 && y0 <= y1;
}
}  // namespace

void paint_plane(Image& plane, const std::vector<Point2>& points, float radius, PlaneBrush mode, float value) {
    if (plane.empty() || points.empty() || plane.channels() != 1) return;
    value = std::clamp(std::isfinite(value) ? value : 0.0f, 0.0f, 1.0f);
    const float r = std::max(0.5f, std::isfinite(radius) ? radius : 0.5f);
    int ia, ja, ib, jb;
    if (!reach_box(points, r, plane.width(), plane.height(), ia, ja, ib, jb)) return;
    for (int y = ja; y <= jb; ++y)
        for (int x = ia; x <= ib; ++x) {
            const float px = float(x) + 0.5f, py = float(y) + 0.5f;
            float d2 = 1e30f;
            for (std::size_t k = 0; k < points.size(); ++k)
                d2 = std::min(d2, segment_distance2(px, py, points[k], points[std::min(k + 1, points.size() - 1)]));
            const float cover = std::clamp(r + 0.5f - std::sqrt(d2), 0.0f, 1.0f);  // a one-pixel soft edge
            if (cover <= 0) continue;
            float& v = plane.at(x, y);
            switch (mode) {
                case PlaneBrush::Paint: v = std::max(v, cover); break;
                case PlaneBrush::Erase: v = std::min(v, 1.0f - cover); break;
                case PlaneBrush::Toward: v += (value - v) * cover; break;
            }
        }
}

void sculpt_depth(Image& edits, const Image& depth, const std::vector<Point2>& points, float radius, SculptMode mode) {
    if (depth.empty() || points.empty()) return;
    const int W = depth.width(), H = depth.height();
    if (!edits.same_size(depth) || edits.channels() != 1) edits = Image(W, H, 1, 0.0f);
    const float r = std::max(1.0f, std::isfinite(radius) ? radius : 1.0f);
    int ia, ja, ib, jb;
    if (!reach_box(points, r, W, H, ia, ja, ib, jb)) return;
    // Smooth: toward the depth averaged over half the brush (a box blur, three passes), computed
    // over the brush's reach (and the blur's) only.
    Image target;
    const int k = std::max(3, int(r / 2) | 1);
    int tx0 = 0, ty0 = 0;
    if (mode == SculptMode::Smooth) {
        const int m = 3 * k;
        tx0 = std::max(0, ia - m);
        ty0 = std::max(0, ja - m);
        const int tx1 = std::min(W - 1, ib + m), ty1 = std::min(H - 1, jb + m);
        target = Image(tx1 - tx0 + 1, ty1 - ty0 + 1, 1);
        for (int y = ty0; y <= ty1; ++y)
            std::copy(depth.row(y) + tx0, depth.row(y) + tx1 + 1, target.row(y - ty0));
        cv::Mat t(target.height(), target.width(), CV_32F, target.data());
        for (int i = 0; i < 3; ++i) cv::blur(t, t, cv::Size(k, k), cv::Point(-1, -1), cv::BORDER_REPLICATE);
    }
    const float amount = 0.25f * r;  // pixels of relief at the brush's centre, per stroke
    for (int y = ja; y <= jb; ++y)
        for (int x = ia; x <= ib; ++x) {
            float w = 0;
            for (const Point2& c : points) {
                const float dx = float(x) + 0.5f - c.x, dy = float(y) + 0.5f - c.y;
                const float q = 1.0f - (dx * dx + dy * dy) / (r * r);
                if (q > 0) w = std::max(w, q * q);  // a smooth bump, not summed over the stroke's samples
            }
            if (w <= 0) continue;
            float& e = edits.at(x, y);
            switch (mode) {
                case SculptMode::Pull: e += amount * w; break;
                case SculptMode::Push: e -= amount * w; break;
                case SculptMode::Smooth: e += (target.at(x - tx0, y - ty0) - depth.at(x, y)) * 0.8f * w; break;
            }
        }
}

Image grabcut_matte(const Image& photo, float bx, float by, float bw, float bh, int iterations) {
    const int W = photo.width(), H = photo.height();
    if (photo.empty() || photo.channels() < 3 || !std::isfinite(bx) || !std::isfinite(by) || !std::isfinite(bw) || !std::isfinite(bh))
        return {};
    const cv::Rect r = cv::Rect(int(std::floor(std::clamp(bx, -1e6f, 1e6f))), int(std::floor(std::clamp(by, -1e6f, 1e6f))),
                                int(std::ceil(std::clamp(bw, 0.0f, 1e6f))), int(std::ceil(std::clamp(bh, 0.0f, 1e6f)))) &
                       cv::Rect(0, 0, W, H);
    if (r.width < 4 || r.height < 4 || (r.width >= W - 1 && r.height >= H - 1)) return {};
    // GrabCut works on 8-bit colour: the photo's sRGB values (un-premultiplied).
    cv::Mat bgr(H, W, CV_8UC3);
    const int nc = photo.channels();
    for (int y = 0; y < H; ++y)
        for (int x = 0; x < W; ++x) {
            const float* p = photo.pixel(x, y);
            const float a = nc >= 4 && p[3] > 1e-4f ? p[3] : 1.0f;
            auto enc = [a](float v) { return linear_to_srgb8(v / a); };
            bgr.at<cv::Vec3b>(y, x) = {enc(p[2]), enc(p[1]), enc(p[0])};
        }
    cv::Mat mask(H, W, CV_8UC1, cv::Scalar(cv::GC_BGD)), bgd, fgd;
    try {
        cv::grabCut(bgr, mask, r, bgd, fgd, std::clamp(iterations, 1, 20), cv::GC_INIT_WITH_RECT);
    } catch (const cv::Exception&) {
        return {};  // GrabCut found no model to fit (a box of one colour)
    }
    Image out(W, H, 1, 0.0f);
    std::size_t on = 0;
    for (int y = 0; y < H; ++y)
        for (int x = 0; x < W; ++x) {
            const unsigned char v = mask.at<unsigned char>(y, x);
            const bool fg = v == cv::GC_FGD || v == cv::GC_PR_FGD;
            out.at(x, y) = fg ? 1.0f : 0.0f;
            on += fg;
        }
    if (on == 0) return {};
    cv::Mat m(H, W, CV_32F, out.data());
    cv::GaussianBlur(m, m, cv::Size(3, 3), 0.8);  // a soft edge of about a pixel
    return out;
}

std::optional<Rgb> photo_albedo_at(const Image& photo, const Image& shading, float fx, float fy) {
    if (photo.empty() || !shading.same_size(photo) || shading.channels() < 3 || photo.channels() < 3) return std::nullopt;
    if (!std::isfinite(fx) || !std::isfinite(fy)) return std::nullopt;
    const int cx = int(std::floor(fx)), cy = int(std::floor(fy));
    if (cx < 0 || cy < 0 || cx >= photo.width() || cy >= photo.height()) return std::nullopt;
    double c[3] = {0, 0, 0}, e[3] = {0, 0, 0};
    for (int y = std::max(0, cy - 1); y <= std::min(photo.height() - 1, cy + 1); ++y)
        for (int x = std::max(0, cx - 1); x <= std::min(photo.width() - 1, cx + 1); ++x) {
            const float* p = photo.pixel(x, y);
            const float a = photo.channels() >= 4 && p[3] > 1e-4f ? p[3] : 1.0f;
            const float* s = shading.pixel(x, y);
            for (int k = 0; k < 3; ++k) {
                c[k] += p[k] / a;
                e[k] += s[k];
            }
        }
    Rgb albedo{float(c[0] / std::max(1e-4, e[0])), float(c[1] / std::max(1e-4, e[1])), float(c[2] / std::max(1e-4, e[2]))};
    const float m = std::max({albedo.r, albedo.g, albedo.b});
    if (m > 1.0f) albedo = {albedo.r / m, albedo.g / m, albedo.b / m};
    return albedo;
}

HairParams with_picked_colour(const HairParams& brush, const Rgb& albedo) {
    HairParams p = brush;
    const Rgb& r0 = brush.root_colour;
    const Rgb& t0 = brush.tip_colour;
    const float dark = std::clamp(luminance_of(r0.r, r0.g, r0.b) / std::max(1e-4f, luminance_of(t0.r, t0.g, t0.b)), 0.0f, 1.0f);
    p.tip_colour = albedo;
    p.root_colour = {albedo.r * dark, albedo.g * dark, albedo.b * dark};
    p.photo_colour = 0.0f;
    return p;
}

std::string embed_plane(const Image& plane, PlaneFormat format) {
    if (format == PlaneFormat::ExrZ)
        return encode_embedded_image(encode_exr({{"Z", &plane, 0, SampleType::Float}}), ".exr");
    PngWriteOptions o;
    o.bits = 16;
    o.dither = false;
    o.srgb = false;
    return encode_embedded_image(encode_png(plane, o), ".png");
}

}  // namespace pelt
