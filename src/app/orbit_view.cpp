#include "orbit_view.hpp"

#include <QMouseEvent>
#include <QtConcurrent/QtConcurrentRun>

#include <algorithm>

#include "qt_image.hpp"

namespace pelt::app {

namespace {
constexpr float kDegreesPerPixel = 0.35f;
const SkewedViewSettings kStart;  // the angle the depth runner renders
}  // namespace

OrbitView::OrbitView(QWidget* parent) : ImageView(parent) {
    setToolTip(tr("Drag to turn the surface, wheel to zoom, double-click for the starting view"));
    connect(&watcher_, &QFutureWatcher<QImage>::finished, this, &OrbitView::rendered);
}

OrbitView::~OrbitView() { watcher_.waitForFinished(); }

void OrbitView::setSurface(const Image& depth, std::shared_ptr<const Image> photo, const QImage& view) {
    depth_ = std::make_shared<const Image>(depth);
    photo_ = photo && photo->same_size(depth) && photo->channels() == 4 ? std::move(photo) : nullptr;
    if (settings_.yaw_deg == kStart.yaw_deg && settings_.tilt_deg == kStart.tilt_deg && !view.isNull()) {
        pending_ = false;
        setImage(view);
    } else {
        render(false);
    }
}

void OrbitView::setAngles(float yaw, float tilt) {
    settings_.yaw_deg = std::clamp(yaw, -85.0f, 85.0f);
    settings_.tilt_deg = std::clamp(tilt, -85.0f, 85.0f);
    render(false);
}

void OrbitView::render(bool quick) {
    if (!depth_) return;
    if (watcher_.isRunning()) {  // the newest angle is rendered next; those in between never
        pending_ = true;
        pendingQuick_ = quick;
        return;
    }
    pending_ = false;
    runningQuick_ = quick;
    SkewedViewSettings s = settings_;
    if (quick) {
        s.max_size = 480;
        s.max_mesh_vertices = 40'000;
    }
    watcher_.setFuture(QtConcurrent::run([depth = depth_, photo = photo_, s]() -> QImage {
        try {
            return to_qimage(skewed_depth(*depth, photo.get(), nullptr, s));
        } catch (const std::exception&) {
            return QImage();  // the view stays as it was
        }
    }));
}

void OrbitView::rendered() {
    const QImage view = watcher_.result();
    const bool quick = runningQuick_;
    if (pending_) render(pendingQuick_);  // the newest angle (this view is a step behind it)
    if (view.isNull()) return;
    setImage(view);
    emit viewRendered(quick);
}

void OrbitView::mousePressEvent(QMouseEvent* event) {
    if (event->button() != Qt::LeftButton || !depth_) return ImageView::mousePressEvent(event);
    orbiting_ = true;
    from_ = event->position();
}

void OrbitView::mouseMoveEvent(QMouseEvent* event) {
    if (!orbiting_) return ImageView::mouseMoveEvent(event);
    const QPointF d = event->position() - from_;
    from_ = event->position();
    settings_.yaw_deg = std::clamp(settings_.yaw_deg + float(d.x()) * kDegreesPerPixel, -85.0f, 85.0f);
    settings_.tilt_deg = std::clamp(settings_.tilt_deg + float(d.y()) * kDegreesPerPixel, -85.0f, 85.0f);
    render(true);
}

void OrbitView::mouseReleaseEvent(QMouseEvent* event) {
    if (!orbiting_) return ImageView::mouseReleaseEvent(event);
    orbiting_ = false;
    render(false);
}

void OrbitView::mouseDoubleClickEvent(QMouseEvent* event) {
    if (event->button() != Qt::LeftButton) return ImageView::mouseDoubleClickEvent(event);
    setAngles(kStart.yaw_deg, kStart.tilt_deg);
    fitToWindow();
}

}  // namespace pelt::app
