// Runs the depth stage and its two views on a worker thread, one computation at a time.
// A new request cancels the one running (through pelt::TaskControl) and waits its turn, so
// requests arriving faster than depth can be computed never pile up, and only the newest
// request's result is ever reported.
#pragma once

#include <memory>
#include <optional>

#include <QFutureWatcher>
#include <QImage>
#include <QObject>
#include <QString>

#include "pelt/depth.hpp"
#include "pelt/image.hpp"
#include "pelt/parallel.hpp"

namespace pelt::app {

struct DepthOutput {
    pelt::Image depth;       // 1 channel, pixels toward the viewer
    pelt::Image shaded;      // linear RGBA, kept for export exactly as shown
    QImage shadedView;       // display copies, converted on the worker too
    QImage skewedView;
    double seconds = 0;      // estimate_depth alone
    float maxDepth = 0;      // pixels
    QString error;           // set when the computation failed
    bool cancelled = false;
    quint64 serial = 0;      // which request this answers
};

class DepthRunner : public QObject {
    Q_OBJECT
public:
    explicit DepthRunner(QObject* parent = nullptr);
    // Cancels the running computation and waits for it, so no worker outlives the runner.
    ~DepthRunner() override;

    // Computes the depth of `photo` with `settings`, superseding every earlier request.
    void request(std::shared_ptr<const pelt::Image> photo, const pelt::DepthSettings& settings);
    // Drops the pending request and cancels the running one; nothing more is reported.
    void cancel();
    // True from a request until its result (or failure) has been reported.
    bool busy() const { return running_ || pending_.has_value(); }

signals:
    void finished(const pelt::app::DepthOutput& output);
    void failed(const QString& message);

private:
    struct Request {
        std::shared_ptr<const pelt::Image> photo;
        pelt::DepthSettings settings;
        quint64 serial = 0;
    };
    static DepthOutput compute(const Request& request, const pelt::TaskControl& control);
    void startPending();
    void jobFinished();

    QFutureWatcher<DepthOutput> watcher_;
    std::shared_ptr<pelt::TaskControl> control_;  // of the running job; shared with its thread
    std::optional<Request> pending_;
    quint64 latest_ = 0;  // serial of the newest request
    bool running_ = false;
};

}  // namespace pelt::app
