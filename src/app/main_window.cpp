#include "main_window.hpp"

#include <QAction>
#include <QDir>
#include <QDockWidget>
#include <QDragEnterEvent>
#include <QDropEvent>
#include <QFile>
#include <QFileDialog>
#include <QFileInfo>
#include <QGuiApplication>
#include <QLabel>
#include <QMenuBar>
#include <QMessageBox>
#include <QMimeData>
#include <QOffscreenSurface>
#include <QSurfaceFormat>
#include <QOpenGLContext>
#include <QUndoStack>
#include <QStatusBar>
#include <QSignalBlocker>
#include <QTabWidget>

#include <optional>

#include "depth_panel.hpp"
#include "hair_canvas.hpp"
#include "paint_session.hpp"
#include "depth_runner.hpp"
#include "image_view.hpp"
#include "pelt/image_io.hpp"
#include "pelt/pipeline.hpp"
#include "pelt/project.hpp"
#include "qt_image.hpp"

namespace pelt::app {

namespace {
const char* kImageFilter =
    QT_TRANSLATE_NOOP("MainWindow", "Photos and projects (*.pelt *.png *.jpg *.jpeg *.tif *.tiff *.exr *.hdr *.pfm *.bmp *.tga *.webp);;"
                                    "Pelt projects (*.pelt);;All files (*)");

// pelt_core takes paths as std::string in the local 8-bit encoding.
std::string native(const QString& path) { return QFile::encodeName(path).toStdString(); }

// The first local file of a drag, or an empty string.
QString droppedFile(const QMimeData* mime) {
    if (!mime || !mime->hasUrls()) return {};
    for (const QUrl& url : mime->urls())
        if (url.isLocalFile()) return url.toLocalFile();
    return {};
}

// Restores the cursor however the scope is left.
struct WaitCursor {
    WaitCursor() { QGuiApplication::setOverrideCursor(Qt::WaitCursor); }
    ~WaitCursor() { QGuiApplication::restoreOverrideCursor(); }
};
}  // namespace

MainWindow::MainWindow(QWidget* parent) : QMainWindow(parent) {
    setWindowTitle(tr("Pelt"));
    setAcceptDrops(true);
    resize(1200, 800);

    photoView_ = new ImageView;
    photoView_->setObjectName("photoView");
    photoView_->setPlaceholderText(tr("Open a photo (File \u203a Open\u2026) or drop one here"));
    shadedView_ = new ImageView;
    shadedView_->setObjectName("shadedView");
    skewedView_ = new ImageView;
    skewedView_->setObjectName("skewedView");
    for (ImageView* v : {shadedView_, skewedView_}) v->setPlaceholderText(tr("The depth appears here once a photo is open"));

    session_ = new PaintSession(this);
    tabs_ = new QTabWidget;
    tabs_->setObjectName("viewTabs");
    tabs_->setDocumentMode(true);
    if (openGlAvailable()) {
        canvas_ = new HairCanvas(session_);
        canvas_->setObjectName("canvas");
        tabs_->addTab(canvas_, tr("Paint"));
    }
    tabs_->addTab(photoView_, tr("Photo"));
    tabs_->addTab(shadedView_, tr("Shaded depth"));
    tabs_->addTab(skewedView_, tr("Skewed 3D"));
    setCentralWidget(tabs_);

    panel_ = new DepthPanel;
    panel_->setObjectName("depthPanel");
    auto* dock = new QDockWidget(tr("Depth"), this);
    dock->setObjectName("depthDock");  // lets saveState() name it
    dock->setAllowedAreas(Qt::LeftDockWidgetArea | Qt::RightDockWidgetArea);
    dock->setWidget(panel_);
    addDockWidget(Qt::RightDockWidgetArea, dock);
    resizeDocks({dock}, {330}, Qt::Horizontal);

    sizeLabel_ = new QLabel;
    depthLabel_ = new QLabel;
    statusBar()->addPermanentWidget(sizeLabel_);
    statusBar()->addPermanentWidget(depthLabel_);

    hairsLabel_ = new QLabel;
    statusBar()->addPermanentWidget(hairsLabel_);
    auto showHairs = [this] {
        hairsLabel_->setText(session_->hasDocument() ? tr("%n hairs", nullptr, int(session_->groom().size())) : QString());
    };
    connect(session_, &PaintSession::groomChanged, this, showHairs);
    connect(session_, &PaintSession::opened, this, [this, showHairs] {
        showHairs();
        updateActions();
        updateTitle();
    });
    connect(session_, &PaintSession::openFailed, this,
            [this](const QString& message) { reportError(message, tr("The document could not be opened for painting.")); });
    connect(session_->undoStack(), &QUndoStack::cleanChanged, this, [this] { updateTitle(); });

    runner_ = new DepthRunner(this);
    connect(runner_, &DepthRunner::finished, this, &MainWindow::showDepth);
    connect(runner_, &DepthRunner::failed, this, [this](const QString& message) {
        depthLabel_->setText(tr("Depth failed"));
        for (ImageView* v : {shadedView_, skewedView_}) v->setPlaceholderText(tr("The depth could not be computed"));
        reportError(message, tr("The depth could not be computed."));
    });
    connect(panel_, &DepthPanel::settingsChanged, this, &MainWindow::recompute);

    buildMenus(dock);
    updateActions();
}

// Defined here, where DepthRunner is complete; the runner (a child) waits for its worker.
MainWindow::~MainWindow() = default;

void MainWindow::buildMenus(QDockWidget* dock) {
    QMenu* file = menuBar()->addMenu(tr("&File"));
    QAction* open = file->addAction(tr("&Open\u2026"), this, &MainWindow::chooseAndOpen);
    open->setShortcut(QKeySequence::Open);
    saveAction_ = file->addAction(tr("&Save"), this, [this] { save(false); });
    saveAction_->setShortcut(QKeySequence::Save);
    saveAsAction_ = file->addAction(tr("Save &As…"), this, [this] { save(true); });
    saveAsAction_->setShortcut(QKeySequence::SaveAs);
    file->addSeparator();
    exportDepthAction_ = file->addAction(tr("Export depth &EXR\u2026"), this, [this] { chooseAndExport(true); });
    exportDepthAction_->setShortcut(QKeySequence(tr("Ctrl+E")));
    exportShadedAction_ = file->addAction(tr("Export &shaded PNG\u2026"), this, [this] { chooseAndExport(false); });
    exportShadedAction_->setShortcut(QKeySequence(tr("Ctrl+Shift+E")));
    file->addSeparator();
    QAction* quit = file->addAction(tr("&Quit"), this, &QWidget::close);
    quit->setShortcut(QKeySequence::Quit);

    QMenu* edit = menuBar()->addMenu(tr("&Edit"));
    QAction* undo = session_->undoStack()->createUndoAction(this, tr("&Undo"));
    undo->setShortcut(QKeySequence::Undo);
    QAction* redo = session_->undoStack()->createRedoAction(this, tr("&Redo"));
    redo->setShortcut(QKeySequence::Redo);
    edit->addAction(undo);
    edit->addAction(redo);

    QMenu* view = menuBar()->addMenu(tr("&View"));
    if (canvas_) {
        QAction* fur = view->addAction(tr("Show &fur (before/after)"));
        fur->setCheckable(true);
        fur->setChecked(true);
        fur->setShortcut(QKeySequence(tr("B")));
        connect(fur, &QAction::toggled, canvas_, &HairCanvas::setShowFur);
        view->addSeparator();
    }
    const QString names[] = {tr("&Photo"), tr("&Shaded depth"), tr("S&kewed 3D")};
    const int first = canvas_ ? 1 : 0;
    for (int i = 0; i < 3; ++i) {
        QAction* a = view->addAction(names[i], this, [this, i, first] { tabs_->setCurrentIndex(first + i); });
        a->setShortcut(QKeySequence(Qt::CTRL | Qt::Key(Qt::Key_1 + i)));
    }
    view->addSeparator();
    QAction* fit = view->addAction(tr("&Fit to window"), this, [this] {
        if (auto* v = qobject_cast<ImageView*>(tabs_->currentWidget())) v->fitToWindow();
        if (auto* c = qobject_cast<HairCanvas*>(tabs_->currentWidget())) c->fitToWindow();
    });
    fit->setShortcut(QKeySequence(tr("Ctrl+0")));
    view->addSeparator();
    view->addAction(dock->toggleViewAction());

    QMenu* help = menuBar()->addMenu(tr("&Help"));
    help->addAction(tr("&About Pelt"), this, [this] {
        QMessageBox::about(this, tr("About Pelt"),
                           tr("<b>Pelt %1</b><p>Paints fur directly into photographs.</p>"
                              "<p>This version estimates a 2.5D depth map from a photo's luminance "
                              "and shows it lit and from a skewed angle.</p>")
                               .arg(QStringLiteral(PELT_VERSION)));
    });
}

bool MainWindow::depthBusy() const { return runner_->busy(); }

bool MainWindow::openFile(const QString& path) {
    pelt::Image image, shown;
    std::optional<pelt::DepthSettings> depth_settings;
    const bool project = pelt::is_project_path(native(path));
    try {
        const WaitCursor wait;
        if (project) {
            // A project: its photo (for the depth), its merged picture (the photo with the fur,
            // as saved) for the Photo tab, and its depth settings.
            const pelt::Document doc = pelt::load_project(native(path));
            image = pelt::read_document_photo(doc, native(path));
            shown = pelt::read_project_picture(doc, native(path), "mergedimage.png");
            depth_settings = doc.depth;
        } else {
            image = pelt::read_image(native(path));
        }
    } catch (const std::exception& e) {
        // pelt's message names the file; the photo shown before stays.
        reportError(QString::fromStdString(e.what()),
                    project ? tr("The project could not be opened.") : tr("The photo could not be opened."));
        return false;
    }
    photo_ = std::make_shared<const pelt::Image>(std::move(image));
    photoPath_ = path;
    lastDir_ = QFileInfo(path).absolutePath();
    photoView_->setImage(to_qimage(shown.empty() ? *photo_ : shown));
    // The old depth belongs to the old photo: neither show nor export it any more.
    depth_ = {};
    shaded_ = {};
    for (ImageView* v : {shadedView_, skewedView_}) {
        v->setImage({});
        v->setPlaceholderText(tr("Computing depth…"));
    }
    setWindowTitle(tr("%1 — Pelt").arg(QFileInfo(path).fileName()));
    sizeLabel_->setText(tr("%1 × %2 px").arg(photo_->width()).arg(photo_->height()));
    statusBar()->showMessage(tr("Opened %1").arg(QDir::toNativeSeparators(path)), 5000);
    updateActions();
    if (depth_settings) {
        const QSignalBlocker block(panel_);  // one recompute below, not one per changed field
        panel_->setSettings(*depth_settings);
    }
    recompute();
    session_->open(path);  // the document to paint: depth, lights and hairs on a worker
    return true;
}

bool MainWindow::openGlAvailable() {
    // Qt's offscreen platform has no OpenGL; elsewhere ask for the context the canvas needs.
    if (QGuiApplication::platformName() == QLatin1String("offscreen")) return false;
    QSurfaceFormat f;
    f.setVersion(3, 3);
    f.setProfile(QSurfaceFormat::CoreProfile);
    QOpenGLContext ctx;
    ctx.setFormat(f);
    if (!ctx.create()) return false;
    const QPair<int, int> v = ctx.format().version();
    return v >= qMakePair(3, 3);
}

bool MainWindow::saveProject(const QString& path) {
    try {
        const WaitCursor wait;
        session_->saveAs(path);
    } catch (const std::exception& e) {
        reportError(QString::fromStdString(e.what()), tr("The project could not be saved; the file on disk is unchanged."));
        return false;
    }
    statusBar()->showMessage(tr("Saved %1").arg(QDir::toNativeSeparators(path)), 5000);
    updateTitle();
    return true;
}

void MainWindow::save(bool choosePath) {
    if (!session_->hasDocument()) return;
    QString path = session_->projectPath();
    if (choosePath || path.isEmpty()) {
        const QString base = QFileInfo(photoPath_).completeBaseName() + ".pelt";
        path = QFileDialog::getSaveFileName(this, tr("Save Project"), QDir(lastDir_).filePath(base), tr("Pelt projects (*.pelt)"));
        if (path.isEmpty()) return;
        if (QFileInfo(path).suffix().compare("pelt", Qt::CaseInsensitive) != 0) path += ".pelt";
    }
    saveProject(path);
}

void MainWindow::updateTitle() {
    const QString name = session_->projectPath().isEmpty() ? QFileInfo(photoPath_).fileName() : QFileInfo(session_->projectPath()).fileName();
    setWindowTitle(name.isEmpty() ? tr("Pelt") : tr("%1[*] — Pelt").arg(name));
    setWindowModified(!session_->undoStack()->isClean());
}

void MainWindow::recompute() {
    if (!photo_) return;
    runner_->request(photo_, panel_->settings());
    depthLabel_->setText(tr("Computing depth…"));
}

void MainWindow::showDepth(const DepthOutput& out) {
    depth_ = out.depth;
    shaded_ = out.shaded;
    shadedView_->setImage(out.shadedView);
    skewedView_->setImage(out.skewedView);
    depthLabel_->setText(tr("Depth %1 s · relief 0–%2 px")
                             .arg(out.seconds, 0, 'f', out.seconds < 10 ? 2 : 1)
                             .arg(double(out.maxDepth), 0, 'f', 1));
    updateActions();
    emit depthUpdated();
}

bool MainWindow::exportDepthExr(const QString& path) {
    if (depth_.empty()) return false;
    try {
        pelt::write_exr_plane(native(path), depth_, "Z");
    } catch (const std::exception& e) {
        reportError(QString::fromStdString(e.what()), tr("The depth could not be exported."));
        return false;
    }
    statusBar()->showMessage(tr("Exported %1").arg(QDir::toNativeSeparators(path)), 5000);
    return true;
}

bool MainWindow::exportShadedPng(const QString& path) {
    if (shaded_.empty()) return false;
    try {
        pelt::write_png(native(path), shaded_);
    } catch (const std::exception& e) {
        reportError(QString::fromStdString(e.what()), tr("The shaded depth could not be exported."));
        return false;
    }
    statusBar()->showMessage(tr("Exported %1").arg(QDir::toNativeSeparators(path)), 5000);
    return true;
}

void MainWindow::chooseAndOpen() {
    const QString path = QFileDialog::getOpenFileName(this, tr("Open Photo or Project"), lastDir_, tr(kImageFilter));
    if (!path.isEmpty()) openFile(path);
}

void MainWindow::chooseAndExport(bool depth) {
    const QString suffix = depth ? QStringLiteral("exr") : QStringLiteral("png");
    const QString base = QFileInfo(photoPath_).completeBaseName() + (depth ? "_depth." : "_shaded.") + suffix;
    QString path = QFileDialog::getSaveFileName(this, depth ? tr("Export Depth") : tr("Export Shaded Depth"),
                                                QDir(lastDir_).filePath(base),
                                                depth ? tr("OpenEXR (*.exr)") : tr("PNG (*.png)"));
    if (path.isEmpty()) return;
    // The writers ignore the name's extension; still, the file should say what it holds.
    if (QFileInfo(path).suffix().compare(suffix, Qt::CaseInsensitive) != 0) path += "." + suffix;
    lastDir_ = QFileInfo(path).absolutePath();
    if (depth) exportDepthExr(path);
    else exportShadedPng(path);
}

void MainWindow::reportError(const QString& message, const QString& headline) {
    statusBar()->showMessage(message, 8000);
    emit errorOccurred(message);
    if (!errorDialogs_) return;
    // Window-modal and non-blocking: a drop event or a worker's report must not wait in exec().
    auto* box = new QMessageBox(QMessageBox::Warning, tr("Pelt"), headline, QMessageBox::Ok, this);
    box->setInformativeText(message);
    box->setAttribute(Qt::WA_DeleteOnClose);
    box->open();
}

void MainWindow::updateActions() {
    if (saveAction_) {
        saveAction_->setEnabled(session_->hasDocument());
        saveAsAction_->setEnabled(session_->hasDocument());
    }
    exportDepthAction_->setEnabled(!depth_.empty());
    exportShadedAction_->setEnabled(!shaded_.empty());
}

void MainWindow::dragEnterEvent(QDragEnterEvent* event) {
    if (!droppedFile(event->mimeData()).isEmpty()) event->acceptProposedAction();
}

void MainWindow::dropEvent(QDropEvent* event) {
    const QString path = droppedFile(event->mimeData());
    if (path.isEmpty()) return;
    event->acceptProposedAction();
    openFile(path);
}

}  // namespace pelt::app
