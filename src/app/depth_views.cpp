#include "depth_views.hpp"

#include <algorithm>
#include <new>

#include <QtConcurrent/QtConcurrentRun>

#include "pelt/depth_view.hpp"
#include "pelt/error.hpp"
#include "qt_image.hpp"

namespace pelt::app {

DepthViews::DepthViews(QObject* parent) : QObject(parent) {
    connect(&watcher_, &QFutureWatcher<DepthViewsOutput>::finished, this, &DepthViews::jobFinished);
}

DepthViews::~DepthViews() {
    cancel();
    watcher_.waitForFinished();
}

void DepthViews::request(std::shared_ptr<const pelt::Image> depth, std::shared_ptr<const pelt::Image> photo) {
    pending_ = Request{std::move(depth), std::move(photo), ++latest_};
    if (running_) control_->cancel();  // it reports back through jobFinished, which starts ours
    else startPending();
}

void DepthViews::cancel() {
    pending_.reset();
    ++latest_;  // whatever is running is now stale
    if (running_) control_->cancel();
}

void DepthViews::startPending() {
    Request req = std::move(*pending_);
    pending_.reset();
    control_ = std::make_shared<pelt::TaskControl>();
    running_ = true;
    // The job shares what it reads (depth and photo), so it stays valid whatever the session does.
    watcher_.setFuture(QtConcurrent::run([req, control = control_] { return compute(req, *control); }));
}

void DepthViews::jobFinished() {
    running_ = false;
    const DepthViewsOutput out = watcher_.result();
    if (pending_) {
        startPending();  // a newer request arrived while this one ran: its result is stale
        return;
    }
    if (out.serial != latest_ || out.cancelled) return;
    if (!out.error.isEmpty()) emit failed(out.error);
    else emit finished(out);
}

DepthViewsOutput DepthViews::compute(const Request& req, const pelt::TaskControl& control) {
    DepthViewsOutput out;
    out.serial = req.serial;
    out.depth = req.depth;
    out.photo = req.photo;
    try {
        const pelt::Image& depth = *req.depth;
        const float* d = depth.data();
        out.maxDepth = depth.empty() ? 0.0f : *std::max_element(d, d + depth.pixel_count());
        // The views cannot be cancelled midway, but a stale request skips them.
        pelt::check_cancelled(&control);
        out.shaded = pelt::shaded_depth(depth);
        out.shadedView = to_qimage(out.shaded);
        pelt::check_cancelled(&control);
        out.skewedView = to_qimage(pelt::skewed_depth(depth, req.photo.get()));
    } catch (const pelt::CancelledError&) {
        out.cancelled = true;
    } catch (const std::bad_alloc&) {
        out.error = QObject::tr("Not enough memory to show the depth of this image");
    } catch (const std::exception& e) {
        out.error = QString::fromStdString(e.what());
    }
    return out;
}

}  // namespace pelt::app
