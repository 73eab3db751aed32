// The fur's orientation field from the photo. See pelt/orientation.hpp.
#include "pelt/orientation.hpp"

#include <algorithm>
#include <cmath>
#include <opencv2/imgproc.hpp>

#include "pelt/error.hpp"

namespace pelt {

namespace {

cv::Mat plane(const Image& im, int channel = 0) {
    cv::Mat m(im.height(), im.width(), CV_32F);
    for (int y = 0; y < im.height(); ++y)
        for (int x = 0; x < im.width(); ++x) m.at<float>(y, x) = im.at(x, y, channel);
    return m;
}

// Gaussian blur of m * w over the blur of w (normalized convolution): the mean of m over the
// window's pixels where w > 0. Where the window holds none, 0.
cv::Mat masked_blur(const cv::Mat& m, const cv::Mat* w, float sigma) {
    cv::Mat out;
    if (!w) {
        cv::GaussianBlur(m, out, cv::Size(0, 0), sigma, sigma, cv::BORDER_REFLECT);
        return out;
    }
    cv::Mat num, den;
    cv::GaussianBlur(m.mul(*w), num, cv::Size(0, 0), sigma, sigma, cv::BORDER_CONSTANT);
    cv::GaussianBlur(*w, den, cv::Size(0, 0), sigma, sigma, cv::BORDER_CONSTANT);
    out = cv::Mat::zeros(m.size(), CV_32F);
    for (int y = 0; y < m.rows; ++y)
        for (int x = 0; x < m.cols; ++x) {
            const float d = den.at<float>(y, x);
            if (d > 1e-6f) out.at<float>(y, x) = num.at<float>(y, x) / d;
        }
    return out;
}

}  // namespace

void structure_tensor_axis(const Image& luma, float gradient_sigma, float window_sigma, Image& axis, Image& coherence,
                           const Image* mask) {
    if (luma.empty() || luma.channels() != 1) throw UsageError("structure tensor: a one-channel image is needed");
    if (mask && (!mask->same_size(luma) || mask->channels() != 1)) throw UsageError("structure tensor: the mask must be the image's size");
    if (!(window_sigma > 0.0f) || !(gradient_sigma >= 0.0f)) throw UsageError("structure tensor: the sigmas must be positive");
    const int W = luma.width(), H = luma.height();
    cv::Mat l = plane(luma);
    if (gradient_sigma > 0.0f) cv::GaussianBlur(l, l, cv::Size(0, 0), gradient_sigma, gradient_sigma, cv::BORDER_REFLECT);
    cv::Mat gx, gy;
    cv::Sobel(l, gx, CV_32F, 1, 0, 3, 1.0 / 8.0, 0, cv::BORDER_REFLECT);
    cv::Sobel(l, gy, CV_32F, 0, 1, 3, 1.0 / 8.0, 0, cv::BORDER_REFLECT);
    cv::Mat w;
    if (mask) {
        w = plane(*mask);
        cv::threshold(w, w, 0.5, 1.0, cv::THRESH_BINARY);
    }
    const cv::Mat* wp = mask ? &w : nullptr;
    const cv::Mat jxx = masked_blur(gx.mul(gx), wp, window_sigma), jyy = masked_blur(gy.mul(gy), wp, window_sigma),
                  jxy = masked_blur(gx.mul(gy), wp, window_sigma);
    axis = Image(W, H, 2, 0.0f);
    coherence = Image(W, H, 1, 0.0f);
    for (int y = 0; y < H; ++y)
        for (int x = 0; x < W; ++x) {
            if (wp && w.at<float>(y, x) <= 0.0f) continue;
            const double a = jxx.at<float>(y, x), b = jyy.at<float>(y, x), c = jxy.at<float>(y, x);
            const double tr = a + b, disc = std::sqrt((a - b) * (a - b) + 4.0 * c * c);
            // The gradients' dominant angle; the strands run across it.
            const double phi = 0.5 * std::atan2(2.0 * c, a - b) + 0.5 * 3.14159265358979323846;
            axis.at(x, y, 0) = float(std::cos(phi));
            axis.at(x, y, 1) = float(std::sin(phi));
            coherence.at(x, y) = tr > 1e-12 ? float(std::clamp(disc / tr, 0.0, 1.0)) : 0.0f;
        }
}

OrientationField estimate_orientation(const Image& photo, const Image* matte, const OrientationOptions& o) {
    if (photo.empty() || photo.channels() < 1) throw UsageError("orientation: no photo");
    if (matte && (!matte->same_size(photo) || matte->channels() != 1)) throw UsageError("orientation: the matte must be the photo's size");
    if (!(o.edge_share >= 0.0f)) throw UsageError("orientation: edge_share must be >= 0");
    if (!(o.window_sigma >= 0.0f)) throw UsageError("orientation: window_sigma must be >= 0 (0: automatic)");
    const int W = photo.width(), H = photo.height();
    Image luma(W, H, 1);
    for (int y = 0; y < H; ++y)
        for (int x = 0; x < W; ++x) {
            const float* p = photo.pixel(x, y);
            const float r = p[0], g = photo.channels() >= 3 ? p[1] : p[0], b = photo.channels() >= 3 ? p[2] : p[0];
            luma.at(x, y) = 0.2126f * linear_to_srgb(std::clamp(r, 0.0f, 1.0f)) + 0.7152f * linear_to_srgb(std::clamp(g, 0.0f, 1.0f)) +
                            0.0722f * linear_to_srgb(std::clamp(b, 0.0f, 1.0f));
        }
    OrientationField f;
    Image axis;
    const float window = o.window_sigma > 0.0f ? o.window_sigma : std::max(2.5f, 0.005f * float(std::min(W, H)));
    structure_tensor_axis(luma, o.gradient_sigma, window, axis, f.coherence, matte);

    // The preferred direction: gravity, turned outward near the matte's edge.
    cv::Mat dist, ox, oy;
    if (matte) {
        cv::Mat in(H, W, CV_8U);
        for (int y = 0; y < H; ++y)
            for (int x = 0; x < W; ++x) in.at<unsigned char>(y, x) = matte->at(x, y) >= 0.5f ? 255 : 0;
        cv::distanceTransform(in, dist, cv::DIST_L2, cv::DIST_MASK_PRECISE);
        cv::Mat smooth;
        cv::GaussianBlur(dist, smooth, cv::Size(0, 0), 2.0, 2.0, cv::BORDER_REPLICATE);
        // Outward: down the distance to the outside.
        cv::Sobel(smooth, ox, CV_32F, 1, 0, 3, -1.0 / 8.0);
        cv::Sobel(smooth, oy, CV_32F, 0, 1, 3, -1.0 / 8.0);
    }
    const float gl = std::hypot(o.gravity_x, o.gravity_y);
    const float gx = gl > 1e-9f ? o.gravity_x / gl : 0.0f, gy = gl > 1e-9f ? o.gravity_y / gl : 1.0f;
    const float reach = std::max(1.0f, o.edge_share * float(std::min(W, H)));
    f.direction = Image(W, H, 2, 0.0f);
    for (int y = 0; y < H; ++y)
        for (int x = 0; x < W; ++x) {
            if (matte && matte->at(x, y) < 0.5f) continue;
            float px = gx, py = gy;
            if (matte) {
                const float n = std::hypot(ox.at<float>(y, x), oy.at<float>(y, x));
                if (n > 1e-6f) {
                    const float k = 2.0f * std::exp(-dist.at<float>(y, x) / reach);
                    px += k * ox.at<float>(y, x) / n;
                    py += k * oy.at<float>(y, x) / n;
                }
            }
            float ax = axis.at(x, y, 0), ay = axis.at(x, y, 1);
            if (ax * px + ay * py < 0.0f) ax = -ax, ay = -ay;
            f.direction.at(x, y, 0) = ax;
            f.direction.at(x, y, 1) = ay;
        }
    if (matte)
        for (int y = 0; y < H; ++y)
            for (int x = 0; x < W; ++x)
                if (matte->at(x, y) < 0.5f) f.coherence.at(x, y) = 0.0f;
    return f;
}

Image orientation_picture(const OrientationField& f) {
    const int W = f.direction.width(), H = f.direction.height();
    Image out(W, H, 4, 0.0f);
    for (int y = 0; y < H; ++y)
        for (int x = 0; x < W; ++x) {
            const float dx = f.direction.at(x, y, 0), dy = f.direction.at(x, y, 1), c = f.coherence.at(x, y);
            float* p = out.pixel(x, y);
            p[3] = 1.0f;
            if (dx == 0.0f && dy == 0.0f) continue;
            const float h = float(std::atan2(dy, dx) / (2.0 * 3.14159265358979323846));
            const float hue = (h < 0 ? h + 1.0f : h) * 6.0f;
            const int sector = int(hue) % 6;
            const float t = hue - std::floor(hue);
            const float rgb[6][3] = {{1, t, 0}, {1 - t, 1, 0}, {0, 1, t}, {0, 1 - t, 1}, {t, 0, 1}, {1, 0, 1 - t}};
            for (int k = 0; k < 3; ++k) p[k] = srgb_to_linear(rgb[sector][k] * std::clamp(c, 0.0f, 1.0f));
        }
    return out;
}

}  // namespace pelt
