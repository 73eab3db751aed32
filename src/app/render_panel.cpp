#include "render_panel.hpp"

#include <QDir>
#include <QCheckBox>
#include <QComboBox>
#include <QCoreApplication>
#include <QFile>
#include <QFileDialog>
#include <QFileInfo>
#include <QFormLayout>
#include <QHBoxLayout>
#include <QLabel>
#include <QProgressBar>
#include <QPushButton>
#include <QSpinBox>
#include <QDoubleSpinBox>
#include <QSignalBlocker>
#include <QVBoxLayout>
#include <QtConcurrent/QtConcurrent>

#include "paint_session.hpp"
#include "pelt/error.hpp"
#include "pelt/image_io.hpp"
#include "pelt/parameters.hpp"
#include "pelt/pipeline.hpp"

namespace pelt::app {

namespace {
std::string native(const QString& path) { return QFile::encodeName(path).toStdString(); }
}  // namespace

// What a render reads and writes; shared with its worker thread.
struct RenderPanel::Job {
    Image depth;
    std::shared_ptr<const Growth> growth;
    Document doc;
    Groom groom;
    LightRig lights;
    RenderOptions options;
    TaskControl control;
    std::atomic<float> progress{0.0f};
    // The stage running (TaskControl::stage): none yet, the colour calibration's pass `step` of
    // at most `steps`, or the render.
    enum Stage { Starting, Calibrating, Rendering };
    std::atomic<int> stage{Starting}, step{0}, steps{0};
    RenderResult result;
    QString error;
    bool cancelled = false;
};

RenderPanel::RenderPanel(PaintSession* session, QWidget* parent) : QWidget(parent), session_(session) {
    auto* form = new QFormLayout;
    model_ = new QComboBox(this);
    model_->setObjectName("renderModel");
    model_->addItem(tr("Each layer's own"), QString());
    model_->addItem(tr("Kajiya-Kay"), QStringLiteral("kajiya-kay"));
    model_->addItem(tr("Marschner"), QStringLiteral("marschner"));
    model_->addItem(tr("Chiang"), QStringLiteral("chiang"));
    samples_ = new QSpinBox(this);
    samples_->setObjectName("renderSamples");
    // Its range and words are the document's (pelt/parameters.hpp).
    const Param<RenderSettings>& spp = *find_render_parameter("samples_per_pixel");
    samples_->setRange(int(spp.min), int(spp.max));
    samples_->setValue(RenderSettings{}.samples_per_pixel);
    samples_->setToolTip(QCoreApplication::translate("pelt::RenderSettings", spp.tooltip));
    allLights_ = new QCheckBox(tr("Every light per hit (less noise, slower)"), this);
    allLights_->setObjectName("renderAllLights");
    // Its words are the document's (pelt/parameters.hpp); its value is the document's.
    const Param<RenderSettings>& plate = *find_render_parameter("match_plate");
    matchPlate_ = new QCheckBox(QCoreApplication::translate("pelt::RenderSettings", plate.label), this);
    matchPlate_->setObjectName("renderMatchPlate");
    matchPlate_->setToolTip(QCoreApplication::translate("pelt::RenderSettings", plate.tooltip));
    matchPlate_->setChecked(RenderSettings{}.match_plate);
    // Adaptive sampling: its range, words and default are the document's (pelt/parameters.hpp).
    const Param<RenderSettings>& noise = *find_render_parameter("noise_threshold");
    noise_ = new QDoubleSpinBox(this);
    noise_->setObjectName("renderNoiseThreshold");
    noise_->setRange(noise.min, noise.max);
    noise_->setDecimals(noise.decimals);
    noise_->setSingleStep(0.05);
    noise_->setSpecialValueText(tr("Off: every pixel takes the samples"));
    noise_->setValue(RenderSettings{}.noise_threshold);
    noise_->setToolTip(QCoreApplication::translate("pelt::RenderSettings", noise.tooltip));
    form->addRow(tr("Shading"), model_);
    form->addRow(QCoreApplication::translate("pelt::RenderSettings", spp.label), samples_);
    form->addRow(QCoreApplication::translate("pelt::RenderSettings", noise.label), noise_);
    form->addRow(allLights_);
    form->addRow(matchPlate_);

    renderButton_ = new QPushButton(tr("Render"), this);
    renderButton_->setObjectName("renderButton");
    cancelButton_ = new QPushButton(tr("Cancel"), this);
    cancelButton_->setObjectName("cancelRender");
    cancelButton_->setEnabled(false);
    auto* buttons = new QHBoxLayout;
    buttons->addWidget(renderButton_);
    buttons->addWidget(cancelButton_);
    progress_ = new QProgressBar(this);
    progress_->setObjectName("renderProgress");
    progress_->setRange(0, 1000);
    progress_->setValue(0);
    progress_->setTextVisible(false);
    status_ = new QLabel(tr("Not rendered yet"), this);
    status_->setObjectName("renderStatus");
    status_->setWordWrap(true);
    exrButton_ = new QPushButton(tr("Export EXR\u2026"), this);
    exrButton_->setObjectName("exportRenderExr");
    pngButton_ = new QPushButton(tr("Export PNG\u2026"), this);
    pngButton_->setObjectName("exportRenderPng");
    exrButton_->setEnabled(false);
    pngButton_->setEnabled(false);
    auto* exports = new QHBoxLayout;
    exports->addWidget(exrButton_);
    exports->addWidget(pngButton_);

    auto* layout = new QVBoxLayout(this);
    layout->addLayout(form);
    layout->addLayout(buttons);
    layout->addWidget(progress_);
    layout->addWidget(status_);
    layout->addLayout(exports);
    layout->addStretch(1);

    connect(renderButton_, &QPushButton::clicked, this, &RenderPanel::start);
    connect(cancelButton_, &QPushButton::clicked, this, &RenderPanel::cancel);
    connect(exrButton_, &QPushButton::clicked, this, [this] {
        const QString p = QFileDialog::getSaveFileName(this, tr("Export Render"), exportSuggestion("exr"), tr("OpenEXR (*.exr)"));
        if (!p.isEmpty()) exportExr(p.endsWith(".exr", Qt::CaseInsensitive) ? p : p + ".exr");
    });
    connect(pngButton_, &QPushButton::clicked, this, [this] {
        const QString p = QFileDialog::getSaveFileName(this, tr("Export Render"), exportSuggestion("png"), tr("PNG (*.png)"));
        if (!p.isEmpty()) exportPng(p.endsWith(".png", Qt::CaseInsensitive) ? p : p + ".png");
    });
    timer_.setInterval(100);
    connect(&timer_, &QTimer::timeout, this, &RenderPanel::poll);
    connect(&watcher_, &QFutureWatcherBase::finished, this, [this] {
        timer_.stop();
        renderButton_->setEnabled(true);
        cancelButton_->setEnabled(false);
        const std::shared_ptr<Job> job = job_;
        if (job->cancelled) {
            progress_->setValue(0);
            status_->setText(tr("Cancelled"));
            emit cancelled();
            return;
        }
        if (!job->error.isEmpty()) {
            progress_->setValue(0);
            status_->setText(tr("Render failed"));
            emit errorOccurred(job->error);
            return;
        }
        result_ = std::move(job->result);
        depth_ = std::move(job->depth);
        progress_->setValue(1000);
        status_->setText(finishedText(*job, double(clock_.elapsed()) / 1000.0));
        exrButton_->setEnabled(true);
        pngButton_->setEnabled(true);
        emit resultChanged();
        emit finished();
    });
    // An edit makes the last render stale: it is no longer shown over the painting.
    // The samples are the document's: shown when it opens, kept in it when changed.
    connect(session_, &PaintSession::opened, this, [this] {
        const QSignalBlocker block(samples_), block_plate(matchPlate_), block_noise(noise_);
        samples_->setValue(session_->document().render.samples_per_pixel);
        matchPlate_->setChecked(session_->document().render.match_plate);
        noise_->setValue(session_->document().render.noise_threshold);
    });
    connect(noise_, qOverload<double>(&QDoubleSpinBox::valueChanged), session_, &PaintSession::setRenderNoiseThreshold);
    connect(samples_, qOverload<int>(&QSpinBox::valueChanged), session_, &PaintSession::setRenderSamples);
    connect(matchPlate_, &QCheckBox::toggled, session_, &PaintSession::setRenderMatchPlate);
    connect(session_, &PaintSession::groomChanged, this, [this] {
        if (result_.composite.empty()) return;
        result_ = {};
        exrButton_->setEnabled(false);
        pngButton_->setEnabled(false);
        progress_->setValue(0);  // the bar is the next render's
        status_->setText(tr("The document changed since the last render"));
        emit resultChanged();
    });
}

RenderPanel::~RenderPanel() {
    if (job_) job_->control.cancel();
    watcher_.waitForFinished();
}

void RenderPanel::start() {
    if (running() || !session_->hasDocument() || session_->busy()) return;
    auto job = std::make_shared<Job>();
    job->depth = session_->depth();
    job->groom = session_->groom();
    job->lights = session_->lights();
    job->growth = session_->growth();
    job->doc = session_->document();
    job->options = document_render_options(job->doc, model_->currentData().toString().toStdString());
    job->options.samples_per_pixel = samples_->value();
    job->options.noise_share = float(noise_->value());
    job->options.all_lights = allLights_->isChecked();
    job->options.control = &job->control;
    job->options.scratch_groom = &job->groom;  // the job's own copy, lent to the render: no second copy of its points
    Job* j = job.get();
    job->control.on_progress = [j](float f) { j->progress.store(f); };
    job->control.on_stage = [j](std::string_view name, int step, int steps) {
        j->step.store(step);
        j->steps.store(steps);
        j->stage.store(name == "calibrate" ? Job::Calibrating : name == "render" ? Job::Rendering : Job::Starting);
    };
    stageShown_ = -1;
    job_ = job;
    renderButton_->setEnabled(false);
    cancelButton_->setEnabled(true);
    progress_->setValue(0);
    status_->setText(tr("Rendering\u2026"));
    clock_.start();
    timer_.start();
    watcher_.setFuture(QtConcurrent::run([job]() {
        try {
            // As pelt-cli render does: the shadow on the fur's own surface only, the colours
            // solved through the model (pelt/pipeline.hpp).
            job->result = render_scene(job->growth->scene, job->groom, job->lights, job->options, true, &job->doc);
        } catch (const CancelledError&) {
            job->cancelled = true;
        } catch (const std::exception& e) {
            job->error = QString::fromStdString(e.what());
        }
    }));
}

void RenderPanel::cancel() {
    if (job_ && running()) job_->control.cancel();
}

void RenderPanel::poll() {
    if (!job_) return;
    const float f = job_->progress.load();
    progress_->setValue(int(f * 1000));
    const double el = double(clock_.elapsed()) / 1000.0;
    // Each stage timed by its own pace: the calibration's passes (how many it takes is known only
    // when it converges) say how far they are, the render how long it has left at the rate it
    // goes since it began, not at the whole wait's.
    const int stage = job_->stage.load();
    if (stage != stageShown_) {
        stageShown_ = stage;
        stageClock_.start();
        stageFrom_ = f;
    }
    const double stageEl = double(stageClock_.elapsed()) / 1000.0;
    const float done = stageFrom_ < 1.0f ? (f - stageFrom_) / (1.0f - stageFrom_) : 0.0f;
    if (stage == Job::Calibrating)
        status_->setText(tr("Matching the photo's colours: pass %1 of at most %2 \u00b7 %3 s").arg(job_->step.load()).arg(job_->steps.load()).arg(el, 0, 'f', 0));
    else if (stage == Job::Rendering && done > 0.02f && stageEl > 0.5)
        status_->setText(tr("Rendering: %1 % \u00b7 %2 s left").arg(int(done * 100)).arg(stageEl * (1.0 - done) / done, 0, 'f', 0));
    else if (stage == Job::Rendering)
        status_->setText(tr("Rendering\u2026 %1 s").arg(el, 0, 'f', 0));
}

QString RenderPanel::finishedText(const Job& job, double waited) const {
    // Everything the artist waited for, from the click: the calibration's passes and the render.
    const RenderResult& r = result_;
    const double pixels = double(r.composite.width()) * double(r.composite.height());
    const double mean = pixels > 0 && r.camera_samples ? double(r.camera_samples) / pixels : 0.0;
    const QString spp = job.options.noise_threshold > 0.0f || job.options.noise_share > 0.0f
                            ? tr("%1 spp (adaptive, %2 on average)").arg(job.options.samples_per_pixel).arg(mean, 0, 'f', 1)
                            : tr("%1 spp").arg(job.options.samples_per_pixel);
    QString text = tr("%1 x %2, %3 hairs, %4 in %5 s").arg(r.composite.width()).arg(r.composite.height()).arg(qulonglong(job.groom.size())).arg(spp).arg(waited, 0, 'f', 1);
    if (r.calibration_passes > 0)
        text += tr(": the colours matched to the photo in %1, %2 s, the render %3 s")
                    .arg(r.calibration_passes == 1 ? tr("1 pass") : tr("%1 passes").arg(r.calibration_passes))
                    .arg(r.calibration_seconds, 0, 'f', 1)
                    .arg(r.seconds, 0, 'f', 1);
    return text;
}

QString RenderPanel::exportSuggestion(const QString& suffix) const {
    // Beside the project (or the photo it was opened from), named after it.
    const QFileInfo source(session_->sourcePath());
    if (session_->sourcePath().isEmpty()) return QString();
    return source.absoluteDir().filePath(source.completeBaseName() + "_render." + suffix);
}

bool RenderPanel::exportExr(const QString& path) {
    if (result_.composite.empty()) return false;
    try {
        write_render_exr(native(path), result_, depth_);
    } catch (const std::exception& e) {
        emit errorOccurred(QString::fromStdString(e.what()));
        return false;
    }
    status_->setText(tr("Exported %1").arg(QDir::toNativeSeparators(path)));
    return true;
}

bool RenderPanel::exportPng(const QString& path) {
    if (result_.composite.empty()) return false;
    try {
        write_png(native(path), result_.composite);
    } catch (const std::exception& e) {
        emit errorOccurred(QString::fromStdString(e.what()));
        return false;
    }
    status_->setText(tr("Exported %1").arg(QDir::toNativeSeparators(path)));
    return true;
}

}  // namespace pelt::app
