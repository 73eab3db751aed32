#include "depth_runner.hpp"

#include <algorithm>
#include <chrono>
#include <new>

#include <QtConcurrent/QtConcurrentRun>

#include "pelt/depth_view.hpp"
#include "pelt/error.hpp"
#include "qt_image.hpp"

namespace pelt::app {

DepthRunner::DepthRunner(QObject* parent) : QObject(parent) {
    connect(&watcher_, &QFutureWatcher<DepthOutput>::finished, this, &DepthRunner::jobFinished);
}

DepthRunner::~DepthRunner() {
    cancel();
    watcher_.waitForFinished();
}

void DepthRunner::request(std::shared_ptr<const pelt::Image> photo, const pelt::DepthSettings& settings) {
    pending_ = Request{std::move(photo), settings, ++latest_};
    if (running_) control_->cancel();  // it reports back through jobFinished, which starts ours
    else startPending();
}

void DepthRunner::cancel() {
    pending_.reset();
    ++latest_;  // whatever is running is now stale
    if (running_) control_->cancel();
}

void DepthRunner::startPending() {
    Request req = std::move(*pending_);
    pending_.reset();
    control_ = std::make_shared<pelt::TaskControl>();
    running_ = true;
    // The job owns copies of everything it touches (the photo by shared pointer), so it stays
    // valid whatever the window does meanwhile.
    watcher_.setFuture(QtConcurrent::run([req, control = control_] { return compute(req, *control); }));
}

void DepthRunner::jobFinished() {
    running_ = false;
    const DepthOutput out = watcher_.result();
    if (pending_) {
        startPending();  // a newer request arrived while this one ran: its result is stale
        return;
    }
    if (out.serial != latest_ || out.cancelled) return;
    if (!out.error.isEmpty()) emit failed(out.error);
    else emit finished(out);
}

DepthOutput DepthRunner::compute(const Request& req, const pelt::TaskControl& control) {
    DepthOutput out;
    out.serial = req.serial;
    try {
        req.settings.validate();
        const auto t0 = std::chrono::steady_clock::now();
        pelt::DepthResult r = pelt::estimate_depth(*req.photo, nullptr, req.settings, &control);
        out.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
        out.depth = std::move(r.depth);
        const float* d = out.depth.data();
        out.maxDepth = out.depth.empty() ? 0.0f : *std::max_element(d, d + out.depth.pixel_count());
        // The views cannot be cancelled midway, but a stale request skips them.
        pelt::check_cancelled(&control);
        out.shaded = pelt::shaded_depth(out.depth);
        out.shadedView = to_qimage(out.shaded);
        pelt::check_cancelled(&control);
        out.skewedView = to_qimage(pelt::skewed_depth(out.depth, req.photo.get()));
    } catch (const pelt::CancelledError&) {
        out.cancelled = true;
    } catch (const std::bad_alloc&) {
        out.error = QObject::tr("Not enough memory to compute the depth of this image");
    } catch (const std::exception& e) {
        out.error = QString::fromStdString(e.what());
    }
    return out;
}

}  // namespace pelt::app
