// The depth tabs' pictures (the shaded depth and the skewed 3D view) of the depth the painting
// session grows hairs on, made on a worker thread, one computation at a time. The depth itself is
// never estimated here: PaintSession owns it (with the layers' region and the depth edits). A new
// request cancels the one running (through pelt::TaskControl) and waits its turn, so only the
// newest request's result is ever reported.
#pragma once

#include <memory>
#include <optional>

#include <QFutureWatcher>
#include <QImage>
#include <QObject>
#include <QString>

#include "pelt/image.hpp"
#include "pelt/parallel.hpp"

namespace pelt::app {

struct DepthViewsOutput {
    std::shared_ptr<const pelt::Image> depth;  // what the views show (shared with the session)
    std::shared_ptr<const pelt::Image> photo;
    pelt::Image shaded;      // linear RGBA, kept for export exactly as shown
    QImage shadedView;       // display copies, converted on the worker too
    QImage skewedView;
    float maxDepth = 0;      // pixels
    QString error;           // set when the computation failed
    bool cancelled = false;
    quint64 serial = 0;      // which request this answers
};

class DepthViews : public QObject {
    Q_OBJECT
public:
    explicit DepthViews(QObject* parent = nullptr);
    // Cancels the running computation and waits for it, so no worker outlives the object.
    ~DepthViews() override;

    // Makes the views of `depth` over `photo`, superseding every earlier request.
    void request(std::shared_ptr<const pelt::Image> depth, std::shared_ptr<const pelt::Image> photo);
    // Drops the pending request and cancels the running one; nothing more is reported.
    void cancel();
    // True from a request until its result (or failure) has been reported.
    bool busy() const { return running_ || pending_.has_value(); }

signals:
    void finished(const pelt::app::DepthViewsOutput& output);
    void failed(const QString& message);

private:
    struct Request {
        std::shared_ptr<const pelt::Image> depth, photo;
        quint64 serial = 0;
    };
    static DepthViewsOutput compute(const Request& request, const pelt::TaskControl& control);
    void startPending();
    void jobFinished();

    QFutureWatcher<DepthViewsOutput> watcher_;
    std::shared_ptr<pelt::TaskControl> control_;  // of the running job; shared with its thread
    std::optional<Request> pending_;
    quint64 latest_ = 0;  // serial of the newest request
    bool running_ = false;
};

}  // namespace pelt::app
