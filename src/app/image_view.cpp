#include "image_view.hpp"

#include <algorithm>
#include <cmath>

#include <QMouseEvent>
#include <QPainter>
#include <QWheelEvent>

#include "pelt/depth_view.hpp"

namespace pelt::app {

namespace {
// The depth views' own background (linear 0.02 grey), so their renders blend into the widget.
const QColor kBackground = [] {
    const int v = int(std::lround(pelt::linear_to_srgb(pelt::ShadedViewSettings{}.background) * 255.0f));
    return QColor(v, v, v);
}();
constexpr double kMinScale = 1.0 / 64, kMaxScale = 32.0;
constexpr int kMargin = 10;  // fitted images keep clear of the widget's edges
}  // namespace

ImageView::ImageView(QWidget* parent) : QWidget(parent) {
    setAttribute(Qt::WA_OpaquePaintEvent);  // paintEvent fills every pixel
    setFocusPolicy(Qt::WheelFocus);
}

void ImageView::setImage(const QImage& image) {
    const bool same_size = !image_.isNull() && image.size() == image_.size();
    image_ = image;
    display_ = image.isNull() ? QImage() : image.convertToFormat(QImage::Format_ARGB32_Premultiplied);
    scaled_ = QImage();
    if (!same_size) fit_ = true;
    update();
}

void ImageView::setPlaceholderText(const QString& text) {
    placeholder_ = text;
    update();
}

void ImageView::fitToWindow() {
    fit_ = true;
    update();
}

double ImageView::displayScale() const {
    if (display_.isNull()) return 1.0;
    if (!fit_) return scale_;
    const double w = std::max(1, width() - 2 * kMargin), h = std::max(1, height() - 2 * kMargin);
    return std::min(w / display_.width(), h / display_.height());
}

QRectF ImageView::imageRect() const {
    const double s = displayScale();
    const QSizeF size(display_.width() * s, display_.height() * s);
    if (!fit_) return {origin_, size};
    return {QPointF((width() - size.width()) / 2, (height() - size.height()) / 2), size};
}

void ImageView::paintEvent(QPaintEvent*) {
    QPainter p(this);
    p.fillRect(rect(), kBackground);
    if (display_.isNull()) {
        p.setPen(QColor(0x9a, 0x9a, 0x9e));
        p.drawText(rect().adjusted(24, 24, -24, -24), Qt::AlignCenter | Qt::TextWordWrap, placeholder_);
        return;
    }
    const QRectF target = imageRect();
    const double s = displayScale();
    if (s < 1.0) {
        // QPainter's smooth transform is bilinear and aliases when shrinking a lot;
        // QImage::scaled averages all source pixels, so shrink once per size and draw 1:1.
        const QSize want(std::max(1, int(std::lround(target.width()))), std::max(1, int(std::lround(target.height()))));
        if (scaled_.size() != want) scaled_ = display_.scaled(want, Qt::IgnoreAspectRatio, Qt::SmoothTransformation);
        p.drawImage(target.topLeft(), scaled_);
    } else {
        // Smooth up to 3x; beyond that the user is inspecting pixels, so show them as squares.
        p.setRenderHint(QPainter::SmoothPixmapTransform, s < 3.0);
        p.drawImage(target, display_);
    }
}

void ImageView::wheelEvent(QWheelEvent* event) {
    if (display_.isNull()) return;
    const double steps = event->angleDelta().y() / 120.0;
    if (steps == 0) return;
    const QRectF r = imageRect();
    const double old_scale = displayScale();
    const double new_scale = std::clamp(old_scale * std::pow(1.2, steps), kMinScale, kMaxScale);
    // Keep the image point under the cursor where it is.
    const QPointF cursor = event->position();
    origin_ = cursor - (cursor - r.topLeft()) * (new_scale / old_scale);
    scale_ = new_scale;
    fit_ = false;
    update();
    event->accept();
}

void ImageView::mousePressEvent(QMouseEvent* event) {
    if (event->button() != Qt::LeftButton || display_.isNull()) return QWidget::mousePressEvent(event);
    dragging_ = true;
    dragFrom_ = event->position();
    setCursor(Qt::ClosedHandCursor);
}

void ImageView::mouseMoveEvent(QMouseEvent* event) {
    if (!dragging_) return QWidget::mouseMoveEvent(event);
    if (fit_) {  // panning leaves fit mode from the current placement; a plain click does not
        origin_ = imageRect().topLeft();
        scale_ = displayScale();
        fit_ = false;
    }
    origin_ += event->position() - dragFrom_;
    dragFrom_ = event->position();
    update();
}

void ImageView::mouseReleaseEvent(QMouseEvent* event) {
    if (!dragging_) return QWidget::mouseReleaseEvent(event);
    dragging_ = false;
    unsetCursor();
}

void ImageView::mouseDoubleClickEvent(QMouseEvent* event) {
    if (event->button() == Qt::LeftButton) fitToWindow();
}

}  // namespace pelt::app
