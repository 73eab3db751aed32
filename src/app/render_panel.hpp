// The render dock: the final render of the painted document (pelt::render, the same renderer and
// inputs as `pelt-cli render`) on a worker thread, with a progress bar, the time remaining and a
// Cancel that answers at once; the result is shown in the canvas (before/after with B) and
// exported as EXR (composite, fur, depth, shadow) or PNG.
#pragma once

#include <QElapsedTimer>
#include <QFutureWatcher>
#include <QTimer>
#include <QWidget>

#include <atomic>
#include <memory>

#include "pelt/parallel.hpp"
#include "pelt/render.hpp"

class QCheckBox;
class QDoubleSpinBox;
class QComboBox;
class QLabel;
class QProgressBar;
class QPushButton;
class QSpinBox;

namespace pelt::app {

class PaintSession;

class RenderPanel : public QWidget {
    Q_OBJECT
public:
    explicit RenderPanel(PaintSession* session, QWidget* parent = nullptr);
    ~RenderPanel() override;

    // Starts a render of the document as it is now; finished() or cancelled() follows.
    void start();
    void cancel();
    bool running() const { return watcher_.isRunning(); }
    // The last render (empty until one finishes), and its depth.
    const RenderResult& result() const { return result_; }
    // Writes the last render; false (with errorOccurred) if there is none or writing failed.
    bool exportExr(const QString& path);
    bool exportPng(const QString& path);

    // Where the export dialogs start: beside the project (or the photo it was opened from), named
    // after it, "NAME_render.SUFFIX"; empty without a document.
    QString exportSuggestion(const QString& suffix) const;
    QSpinBox* samples() const { return samples_; }
    QComboBox* model() const { return model_; }

signals:
    void finished();
    void cancelled();
    void errorOccurred(const QString& message);
    void resultChanged();   // a new render to show, or none (the document changed)

private:
    struct Job;
    void poll();
    QString finishedText(const Job& job, double waited) const;

    PaintSession* session_;
    QComboBox* model_ = nullptr;
    QSpinBox* samples_ = nullptr;
    QCheckBox* allLights_ = nullptr;
    QCheckBox* matchPlate_ = nullptr;  // the document's render.match_plate
    QDoubleSpinBox* noise_ = nullptr;  // the document's render.noise_threshold
    QPushButton* renderButton_ = nullptr;
    QPushButton* cancelButton_ = nullptr;
    QPushButton* exrButton_ = nullptr;
    QPushButton* pngButton_ = nullptr;
    QProgressBar* progress_ = nullptr;
    QLabel* status_ = nullptr;
    std::shared_ptr<Job> job_;
    QFutureWatcher<void> watcher_;
    QTimer timer_;
    QElapsedTimer clock_;       // since Render was pressed
    QElapsedTimer stageClock_;  // since the stage shown began
    int stageShown_ = -1;
    float stageFrom_ = 0.0f;    // the progress the stage began at
    RenderResult result_;
    Image depth_;
};

}  // namespace pelt::app
