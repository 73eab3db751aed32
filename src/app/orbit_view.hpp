// The skewed 3D view of the depth, orbited with the mouse: a left drag turns the surface (yaw)
// and tips it (tilt), the wheel zooms, a double click goes back to the starting angle. While the
// mouse drags, a quick view (a coarser mesh, a smaller picture) is rendered on a worker thread,
// newest angle first; the full view follows the release. The UI thread never renders.
#pragma once

#include <QFutureWatcher>
#include <QImage>

#include <memory>

#include "image_view.hpp"
#include "pelt/depth_view.hpp"
#include "pelt/image.hpp"

namespace pelt::app {

class OrbitView : public ImageView {
    Q_OBJECT
public:
    explicit OrbitView(QWidget* parent = nullptr);
    ~OrbitView() override;

    // A new depth (and its photo, RGBA of the same size, or null). `view` is the surface as seen
    // from the starting angle, already rendered: shown at once when the angle is that one.
    void setSurface(const Image& depth, std::shared_ptr<const Image> photo, const QImage& view);
    // The view angle in degrees; renders the full view.
    void setAngles(float yaw, float tilt);
    float yaw() const { return settings_.yaw_deg; }
    float tilt() const { return settings_.tilt_deg; }
    bool rendering() const { return watcher_.isRunning() || pending_; }

signals:
    void viewRendered(bool quick);  // a rendered view is shown

protected:
    void mousePressEvent(QMouseEvent* event) override;
    void mouseMoveEvent(QMouseEvent* event) override;
    void mouseReleaseEvent(QMouseEvent* event) override;
    void mouseDoubleClickEvent(QMouseEvent* event) override;

private:
    void render(bool quick);
    void rendered();

    std::shared_ptr<const Image> depth_, photo_;
    SkewedViewSettings settings_;
    QFutureWatcher<QImage> watcher_;
    bool pending_ = false, pendingQuick_ = false, runningQuick_ = false;
    bool orbiting_ = false;
    QPointF from_;
};

}  // namespace pelt::app
