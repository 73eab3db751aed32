#include "main_window.hpp"

#include "orbit_view.hpp"

#include <QAction>
#include <QActionGroup>
#include <QToolBar>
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
#include <QCloseEvent>
#include <QDateTime>
#include <QMimeData>
#include <QPushButton>
#include <QSettings>
#include <QStandardPaths>
#include <QUndoView>
#include <QOffscreenSurface>
#include <QSurfaceFormat>
#include <QOpenGLContext>
#include <QUndoStack>
#include <QStatusBar>
#include <QSignalBlocker>
#include <QTabWidget>
#include <QStackedWidget>
#include <QIcon>
#include <QPixmap>
#include <QLocale>
#include <QVBoxLayout>
#include <QListWidget>
#include <QDialogButtonBox>
#include <QDialog>

#include <functional>
#include <optional>

#include "brush_panel.hpp"
#include "depth_panel.hpp"
#include "hair_canvas.hpp"
#include "layers_panel.hpp"
#include "lights_panel.hpp"
#include "paint_session.hpp"
#include "render_panel.hpp"
#include "start_page.hpp"
#include "depth_views.hpp"
#include "image_view.hpp"
#include "pelt/document_json.hpp"
#include "pelt/image_io.hpp"
#include "pelt/pipeline.hpp"
#include "pelt/usd_export.hpp"
#include <QtConcurrent/QtConcurrentRun>

#include "pelt/autosave.hpp"
#include "pelt/orientation.hpp"
#include "pelt/project.hpp"
#include "qt_image.hpp"

namespace pelt::app {

namespace {
const char* kImageFilter =
    QT_TRANSLATE_NOOP("MainWindow", "Photos and projects (*.pelt *.json *.png *.jpg *.jpeg *.tif *.tiff *.exr *.hdr *.pfm *.bmp *.tga *.webp *.ora);;"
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

    buildViews();
    QDockWidget* dock = buildDocks();
    buildStatusBar();
    connectDepth();
    connectSession();
    buildMenus(dock);
    updateActions();
    QSettings settings;
    restoreGeometry(settings.value("window/geometry").toByteArray());
    restoreState(settings.value("window/state").toByteArray());
}

// The central views: the canvas (with OpenGL), the photo, the depth views and the photo's
// strands in tabs, behind the start page until a file is opened; and the session they show.
void MainWindow::buildViews() {
    photoView_ = new ImageView;
    photoView_->setObjectName("photoView");
    photoView_->setPlaceholderText(tr("Open a photo (File \u203a Open\u2026) or drop one here"));
    shadedView_ = new ImageView;
    shadedView_->setObjectName("shadedView");
    skewedView_ = new OrbitView;
    skewedView_->setObjectName("skewedView");
    for (ImageView* v : std::initializer_list<ImageView*>{shadedView_, skewedView_}) v->setPlaceholderText(tr("The depth appears here once a photo is open"));

    session_ = new PaintSession(this);
    // The hair budget (docs/user-guide.md): a stroke that would pass it is refused before it grows.
    session_->setHairBudget(QSettings().value("painting/hairBudget", qulonglong(pelt::GroomOptions{}.max_hairs)).toULongLong());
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
    strandsView_ = new ImageView;
    strandsView_->setObjectName("strandsView");
    strandsView_->setPlaceholderText(tr("The photo's strands appear here once a photo is open"));
    strandsView_->setToolTip(tr("Which way the photo's strands run (hue: red right, green down, cyan left, violet up) and how clearly "
                                "(brightness): what the brush's Along the photo's strands and a new fill follow"));
    tabs_->addTab(strandsView_, tr("Photo strands"));
    connect(tabs_, &QTabWidget::currentChanged, this, [this] { updateStrands(); });
    connect(&strandsWatcher_, &QFutureWatcher<QImage>::finished, this, [this] {
        strandsView_->setImage(strandsWatcher_.result());
        updateStrands();  // the photo may have changed while it ran
    });
    // Until a file is opened, the start page: Open, the recent files, the examples.
    startPage_ = new StartPage;
    central_ = new QStackedWidget;
    central_->addWidget(startPage_);
    central_->addWidget(tabs_);
    setCentralWidget(central_);
    connect(startPage_, &StartPage::openRequested, this, &MainWindow::chooseAndOpen);
    connect(startPage_, &StartPage::fileChosen, this, [this](const QString& path) { openFile(path); });
}

// The docks: depth, brush, layers, lights, history and render; returns the depth dock.
QDockWidget* MainWindow::buildDocks() {
    panel_ = new DepthPanel;
    panel_->setObjectName("depthPanel");
    auto* dock = new QDockWidget(tr("Depth"), this);
    dock->setObjectName("depthDock");  // lets saveState() name it
    dock->setAllowedAreas(Qt::LeftDockWidgetArea | Qt::RightDockWidgetArea);
    dock->setWidget(panel_);
    addDockWidget(Qt::RightDockWidgetArea, dock);
    resizeDocks({dock}, {330}, Qt::Horizontal);

    brushPanel_ = new BrushPanel(session_);
    QDockWidget* brushDock = addPanel(brushPanel_, "brush", tr("Brush"));
    tabifyDockWidget(brushDock, dock);
    brushDock->raise();
    layersPanel_ = new LayersPanel(session_);
    QDockWidget* layersDock = addPanel(layersPanel_, "layers", tr("Layers"));
    lightsPanel_ = new LightsPanel(session_);
    QDockWidget* lightsDock = addPanel(lightsPanel_, "lights", tr("Lights"));
    auto* history = new QUndoView(session_->undoStack());
    history->setEmptyLabel(tr("<opened>"));
    QDockWidget* historyDock = addPanel(history, "history", tr("History"));
    renderPanel_ = new RenderPanel(session_);
    QDockWidget* renderDock = addPanel(renderPanel_, "render", tr("Render"));
    tabifyDockWidget(dock, renderDock);
    tabifyDockWidget(dock, lightsDock);
    brushDock->raise();
    connect(renderPanel_, &RenderPanel::errorOccurred, this,
            [this](const QString& m) { reportError(m, tr("The render failed.")); });
    connect(renderPanel_, &RenderPanel::resultChanged, this, [this] {
        if (canvas_) {
            canvas_->setRender(renderPanel_->result().composite);
            if (!renderPanel_->result().composite.empty()) tabs_->setCurrentWidget(canvas_);
        }
    });
    tabifyDockWidget(layersDock, historyDock);
    layersDock->raise();
    docks_ = {brushDock, dock, layersDock, historyDock, renderDock, lightsDock};
    return dock;
}

// The status bar: the picture's size, the depth's state, the hairs against the budget.
void MainWindow::buildStatusBar() {
    sizeLabel_ = new QLabel;
    depthLabel_ = new QLabel;
    depthLabel_->setObjectName("depthLabel");
    statusBar()->addPermanentWidget(sizeLabel_);
    statusBar()->addPermanentWidget(depthLabel_);

    hairsLabel_ = new QLabel;
    statusBar()->addPermanentWidget(hairsLabel_);
    // The hairs against the hair budget, and the memory they take (the groom and the canvas's
    // buffers and tiles); the tooltip says what a stroke past the budget does.
    auto showHairs = [this] {
        if (!session_->hasDocument()) {
            hairsLabel_->setText(QString());
            return;
        }
        const double bytes = double(session_->groom().bytes()) + (canvas_ ? double(canvas_->memoryBytes()) : 0.0);
        const QLocale locale;
        const QString text = tr("%1 of %2 hairs · %3 GB")
                                 .arg(locale.toString(qulonglong(session_->groom().size())), locale.toString(qulonglong(session_->hairBudget())),
                                      locale.toString(bytes / 1e9, 'f', 2));
        if (hairsLabel_->text() != text) hairsLabel_->setText(text);
    };
    hairsLabel_->setToolTip(tr("Hairs in the document against the hair budget (Preferences: painting/hairBudget), and the memory "
                               "they take with the canvas's buffers. A stroke that would pass the budget, or the memory free, is "
                               "refused before it grows, and says so."));
    connect(session_, &PaintSession::groomChanged, this, showHairs);
    if (canvas_) connect(canvas_, &HairCanvas::frameDrawn, this, showHairs);  // the canvas's buffers fill a slice a frame
    connect(session_, &PaintSession::opened, this, [this, showHairs] {
        showDocument();
        showHairs();
        updateActions();
        updateTitle();
    });
}

// The depth tabs and the depth panel, following the session.
void MainWindow::connectDepth() {
    // The depth tabs show the session's depth (the one the hairs grow on) after every change.
    views_ = new DepthViews(this);
    connect(views_, &DepthViews::finished, this, &MainWindow::showDepth);
    connect(views_, &DepthViews::failed, this, [this](const QString& message) {
        depthLabel_->setText(tr("Depth failed"));
        for (ImageView* v : std::initializer_list<ImageView*>{shadedView_, skewedView_}) v->setPlaceholderText(tr("The depth could not be shown"));
        reportError(message, tr("The depth could not be shown."));
    });
    connect(session_, &PaintSession::rebuilt, this, &MainWindow::requestDepthViews);
    // The depth panel edits the session's document (undoably), and follows undo and redo.
    connect(panel_, &DepthPanel::settingsChanged, this, [this] {
        session_->setDepthSettings(panel_->settings());
        if (session_->rebuilding()) depthLabel_->setText(tr("Computing depth…"));
    });
    connect(session_, &PaintSession::depthChanged, this, [this](const pelt::DepthSettings& d) {
        depthLabel_->setText(tr("Computing depth…"));
        if (panel_->settings() == d) return;
        const QSignalBlocker block(panel_);
        panel_->setSettings(d);
    });
}

// What the window does as the session opens, fails, edits, saves and grows.
void MainWindow::connectSession() {
    connect(session_, &PaintSession::openFailed, this, [this](const QString& message) {
        const bool opening = !openingPath_.isEmpty();
        openingPath_.clear();
        reportError(message, opening ? tr("The file could not be opened.") : tr("The document could not be updated."));
    });
    connect(session_->undoStack(), &QUndoStack::cleanChanged, this, [this] { updateTitle(); });
    // Every edit hands the autosaver a snapshot; it writes the newest at its interval, off this thread.
    connect(session_->undoStack(), &QUndoStack::indexChanged, this, [this] {
        if (autosaver_) autosaver_->update(session_->documentToSave());
    });
    connect(session_, &PaintSession::opened, this, [this] {
        startAutosave();
        updateStrands();
    });

    // Growth never blocks the window: a stroke that takes a while says how far it is, Esc cancels
    // it, and one over the hair budget says why it was not grown.
    connect(session_, &PaintSession::notice, this, [this](const QString& m) { statusBar()->showMessage(m, 8000); });
    // Saving runs on a worker: its progress in the status bar, its outcome when it ends.
    connect(session_, &PaintSession::saveProgress, this, [this](float f) {
        statusBar()->showMessage(tr("Saving %1\u2026 %2 %").arg(QFileInfo(session_->savingPath()).fileName()).arg(int(f * 100.0f)));
    });
    connect(session_, &PaintSession::saved, this, &MainWindow::saveFinished);
    connect(session_, &PaintSession::saveFailed, this, [this](const QString&, const QString& message) {
        lastSaveFailed_ = true;
        closeAfterSave_ = false;
        reportError(message, tr("The project could not be saved; the file on disk is unchanged."));
    });
    connect(session_, &PaintSession::growthRefused, this,
            [this](const QString& m) { reportError(m, tr("The stroke would pass the hair budget.")); });
    growthTimer_.setInterval(250);
    connect(&growthTimer_, &QTimer::timeout, this, [this] {
        const bool slow = session_->growing() && session_->growthSeconds() > 0.4;
        if (cancelStrokeAction_) cancelStrokeAction_->setEnabled(session_->growing() || session_->stroking());
        if (slow) {
            statusBar()->showMessage(tr("Growing the stroke… %1 % (Esc cancels it)").arg(int(std::lround(100.0 * session_->growthProgress()))), 1000);
            showingGrowth_ = true;
        } else if (showingGrowth_ && !session_->growing()) {
            statusBar()->clearMessage();
            showingGrowth_ = false;
        }
    });
    growthTimer_.start();
}

// Defined here, where DepthViews is complete; it (a child) waits for its worker.
MainWindow::~MainWindow() {
    // The session and its undo stack are children, destroyed after this class's part of the
    // window is gone; the stack says it changed as it is cleared: nothing may reach this window then.
    session_->undoStack()->disconnect(this);
    session_->disconnect(this);
}

// The menu bar, in its order: File, Tools (and the tool bar), Edit, View, Help.
void MainWindow::buildMenus(QDockWidget* dock) {
    buildFileMenu();
    buildToolsMenu();
    buildEditMenu();
    buildViewMenu(dock);
    buildHelpMenu();
}

void MainWindow::buildFileMenu() {
    QMenu* file = menuBar()->addMenu(tr("&File"));
    QAction* open = file->addAction(tr("&Open\u2026"), this, &MainWindow::chooseAndOpen);
    open->setShortcut(QKeySequence::Open);
    recentMenu_ = file->addMenu(tr("Open &Recent"));
    connect(recentMenu_, &QMenu::aboutToShow, this, &MainWindow::fillRecentMenu);
    saveAction_ = file->addAction(tr("&Save"), this, [this] { save(false); });
    saveAction_->setShortcut(QKeySequence::Save);
    saveAsAction_ = file->addAction(tr("Save &As…"), this, [this] { save(true); });
    saveAsAction_->setShortcut(QKeySequence(tr("Ctrl+Shift+S")));  // QKeySequence::SaveAs is empty on some platforms
    file->addSeparator();
    exportDepthAction_ = file->addAction(tr("Export depth &EXR\u2026"), this, [this] { chooseAndExport(true); });
    exportDepthAction_->setShortcut(QKeySequence(tr("Ctrl+E")));
    exportShadedAction_ = file->addAction(tr("Export &shaded PNG\u2026"), this, [this] { chooseAndExport(false); });
    exportShadedAction_->setShortcut(QKeySequence(tr("Ctrl+Shift+E")));
    exportUsdAction_ = file->addAction(tr("Export groom as &USD…"), this, &MainWindow::chooseAndExportUsd);
    exportUsdAction_->setShortcut(QKeySequence(tr("Ctrl+Alt+E")));
    file->addSeparator();
    QAction* quit = file->addAction(tr("&Quit"), this, &QWidget::close);
    quit->setShortcut(QKeySequence::Quit);
}

void MainWindow::buildToolsMenu() {
    // Tools: one checked at a time, on a toolbar and in the Tools menu. A brush tool is a stroke
    // tool of the session; the canvas's own modes (matte tools, eyedropper) are off for it.
    QMenu* tools = menuBar()->addMenu(tr("&Tools"));
    QToolBar* toolbar = addToolBar(tr("Tools"));
    toolbar->setObjectName("toolBar");
    auto* group = new QActionGroup(this);
    toolGroup_ = group;
    struct ToolDef {
        QString text, name, key, tip;
        std::function<void()> select;
    };
    auto stroke = [this](pelt::Tool t) {
        return [this, t] {
            session_->setTool(t);
            session_->selectStroke(-1);  // the brush dock shows the brush again
            if (canvas_) {
                canvas_->setEyedropper(false);
                canvas_->setCanvasTool(CanvasTool::None);
            }
            brushPanel_->setCanvasTool(CanvasTool::None, false);
        };
    };
    auto canvasMode = [this](CanvasTool tool, bool eyedropper) {
        return [this, tool, eyedropper] {
            if (!canvas_) return;
            if (tool != CanvasTool::Select) session_->selectStroke(-1);
            canvas_->setCanvasTool(tool);
            canvas_->setEyedropper(eyedropper);
            brushPanel_->setCanvasTool(tool, eyedropper);
        };
    };
    const std::vector<ToolDef> defs = {
        {tr("&Grow"), "toolGrow", "B", tr("Grow fur along the stroke (B, as a painting program's brush, or G)"), stroke(pelt::Tool::Grow)},
        {tr("&Comb"), "toolComb", "C", tr("Comb the layer's fur along the stroke"), stroke(pelt::Tool::Comb)},
        {tr("&Erase"), "toolErase", "E", tr("Erase the layer's fur under the brush"), stroke(pelt::Tool::Erase)},
        {tr("&Matte brush"), "toolMatte", "M", tr("Paint where the layer's fur may grow (its matte)"), canvasMode(CanvasTool::MatteBrush, false)},
        {tr("Matte e&raser"), "toolMatteEraser", "Shift+M", tr("Paint where it may not"), canvasMode(CanvasTool::MatteEraser, false)},
        {tr("&Length map"), "toolLengthMap", "L", tr("Paint the layer's length map toward the brush's map value"), canvasMode(CanvasTool::LengthMap, false)},
        {tr("&Density map"), "toolDensityMap", "D", tr("Paint the layer's density map toward the brush's map value"), canvasMode(CanvasTool::DensityMap, false)},
        {tr("&Smart matte"), "toolSmartMatte", "S", tr("Drag a box around the object: its matte snaps to the object's edges (GrabCut)"),
         canvasMode(CanvasTool::SmartMatte, false)},
        {tr("Holdout brush"), "toolHoldout", "H",
         tr("Paint what lies in front of the layer's fur (a leaf, an eye): the fur is not drawn over it and casts no shadow on it"),
         canvasMode(CanvasTool::HoldoutBrush, false)},
        {tr("Holdout eraser"), "toolHoldoutEraser", "Shift+H", tr("Paint where the layer's fur shows again"),
         canvasMode(CanvasTool::HoldoutEraser, false)},
        {tr("Smart holdout"), "toolSmartHoldout", "Shift+S",
         tr("Drag a box around the object in front of the fur: its holdout snaps to the object's edges (GrabCut)"),
         canvasMode(CanvasTool::SmartHoldout, false)},
        {tr("&Pull depth"), "toolPull", "P", tr("Raise the estimated surface under the brush"), canvasMode(CanvasTool::PullDepth, false)},
        {tr("Pus&h depth"), "toolPush", "Shift+P", tr("Lower the estimated surface under the brush"), canvasMode(CanvasTool::PushDepth, false)},
        {tr("Sm&ooth depth"), "toolSmooth", "O", tr("Even out the estimated surface under the brush"), canvasMode(CanvasTool::SmoothDepth, false)},
        {tr("Pick &colour"), "toolPick", "I", tr("Eyedropper: click the photo to take the brush's colour from it"), canvasMode(CanvasTool::None, true)},
        {tr("Se&lect stroke"), "toolSelect", "V",
         tr("Click a stroke to edit it: the brush dock then shows and changes its parameters (Esc deselects, Delete deletes it)"),
         canvasMode(CanvasTool::Select, false)},
    };
    for (const ToolDef& t : defs) {
        QAction* a = tools->addAction(t.text);
        a->setObjectName(t.name);
        a->setCheckable(true);
        if (t.name == "toolGrow") a->setShortcuts({QKeySequence(t.key), QKeySequence(tr("G"))});
        else a->setShortcut(QKeySequence(t.key));
        a->setToolTip(t.tip);
        a->setChecked(t.name == "toolGrow");
        group->addAction(a);
        toolbar->addAction(a);
        connect(a, &QAction::triggered, this, t.select);
    }
    connect(session_, &PaintSession::smartMatteDone, this, [this](bool found) {
        const bool holdout = session_->smartMatteTarget() == PaintSession::LayerImage::Holdout;
        statusBar()->showMessage(!found    ? tr("Smart matte found no object in that box")
                                 : holdout ? tr("Smart holdout: the object in front of the fur is set; refine it with the holdout brush (H)")
                                           : tr("Smart matte: the object's matte is set; refine it with the matte brush (M)"),
                                 6000);
    });
}

void MainWindow::buildEditMenu() {
    QMenu* edit = menuBar()->addMenu(tr("&Edit"));
    QAction* undo = session_->undoStack()->createUndoAction(this, tr("&Undo"));
    undo->setShortcut(QKeySequence::Undo);
    QAction* redo = session_->undoStack()->createRedoAction(this, tr("&Redo"));
    redo->setShortcut(QKeySequence::Redo);
    edit->addAction(undo);
    edit->addAction(redo);
    edit->addSeparator();
    // Esc is the canvas's (deselect) unless a stroke is growing: the action is on only then.
    cancelStrokeAction_ = edit->addAction(tr("&Cancel growing stroke"), this, [this] { session_->cancelStroke(); });
    cancelStrokeAction_->setObjectName("cancelStroke");
    cancelStrokeAction_->setShortcut(QKeySequence(Qt::Key_Escape));
    cancelStrokeAction_->setEnabled(false);
}

// The view: before/after, the tabs, fit, zoom and the brush's size (with the canvas), the dock.
void MainWindow::buildViewMenu(QDockWidget* dock) {
    QMenu* view = menuBar()->addMenu(tr("&View"));
    if (canvas_) {
        // Before/after on a key no painting program gives a tool (B is the brush in Krita and
        // Photoshop): the photo alone while it is off, and the status bar says so.
        QAction* fur = view->addAction(tr("Show &fur (before/after)"));
        fur->setObjectName("showFur");
        fur->setCheckable(true);
        fur->setChecked(true);
        fur->setShortcut(QKeySequence(Qt::Key_Backslash));
        connect(fur, &QAction::toggled, this, [this](bool on) {
            if (!on) statusBar()->showMessage(tr("Before: the photo alone, the fur hidden (\\ shows it again)"));
            else statusBar()->clearMessage();
        });
        documentActions_ << fur;
        connect(fur, &QAction::toggled, canvas_, &HairCanvas::setShowFur);
        view->addSeparator();
    }
    // The tabs in order, Ctrl+1 to Ctrl+4 (the first, Paint, only with the canvas).
    const QString names[] = {tr("P&aint"), tr("&Photo"), tr("&Shaded depth"), tr("S&kewed 3D")};
    const int first = canvas_ ? 0 : 1;
    for (int i = first; i < 4; ++i) {
        QAction* a = view->addAction(names[i], this, [this, i, first] { tabs_->setCurrentIndex(i - first); });
        a->setShortcut(QKeySequence(Qt::CTRL | Qt::Key(Qt::Key_1 + i - first)));
    }
    view->addSeparator();
    QAction* fit = view->addAction(tr("&Fit to window"), this, [this] {
        if (auto* v = qobject_cast<ImageView*>(tabs_->currentWidget())) v->fitToWindow();
        if (auto* c = qobject_cast<HairCanvas*>(tabs_->currentWidget())) c->fitToWindow();
    });
    fit->setShortcuts({QKeySequence(tr("Ctrl+0")), QKeySequence(tr("F"))});
    if (canvas_) {
        // Window-wide, so they work while a dock control has the focus (a text field keeps the
        // keys it types).
        auto onCanvas = [this](auto f) {
            return [this, f] {
                if (tabs_->currentWidget() == canvas_) f(canvas_);
            };
        };
        // As Krita: = and + (either shift), the keypad's + and -.
        QAction* in = view->addAction(tr("Zoom &in"), this, onCanvas([](HairCanvas* c) { c->zoomCentred(1.25); }));
        in->setObjectName("zoomIn");
        in->setShortcuts({QKeySequence(Qt::Key_Equal), QKeySequence(Qt::Key_Plus), QKeySequence(Qt::SHIFT | Qt::Key_Plus),
                          QKeySequence(Qt::KeypadModifier | Qt::Key_Plus)});
        QAction* out = view->addAction(tr("Zoom &out"), this, onCanvas([](HairCanvas* c) { c->zoomCentred(0.8); }));
        out->setObjectName("zoomOut");
        out->setShortcuts({QKeySequence(Qt::Key_Minus), QKeySequence(Qt::KeypadModifier | Qt::Key_Minus)});
        QAction* actual = view->addAction(tr("&Actual pixels"), this, onCanvas([](HairCanvas* c) { c->actualPixels(); }));
        actual->setShortcut(QKeySequence(tr("1")));
        view->addSeparator();
        QAction* smaller = view->addAction(tr("S&maller brush"), this, [this] { session_->setBrushRadius(session_->brushRadius() / 1.15f); });
        smaller->setShortcut(QKeySequence(tr("[")));
        QAction* larger = view->addAction(tr("&Larger brush"), this, [this] { session_->setBrushRadius(session_->brushRadius() * 1.15f); });
        larger->setShortcut(QKeySequence(tr("]")));
        documentActions_ << in << out << actual << smaller << larger;
    }
    documentActions_ << fit;
    view->addSeparator();
    view->addAction(dock->toggleViewAction());
}

void MainWindow::buildHelpMenu() {
    QMenu* help = menuBar()->addMenu(tr("&Help"));
    help->addAction(tr("&Keyboard shortcuts"), this, [this] {
        QMessageBox::information(this, tr("Keyboard shortcuts"), shortcutsHelp());
    });
    help->addAction(tr("&About Pelt"), this, [this] {
        QMessageBox::about(this, tr("About Pelt"),
                           tr("<b>Pelt %1</b><p>Paints fur directly into photographs.</p>"
                              "<p>This version estimates a 2.5D depth map from a photo's luminance "
                              "and shows it lit and from a skewed angle.</p>")
                               .arg(QStringLiteral(PELT_VERSION)));
    });
}

bool MainWindow::depthBusy() const { return session_->loading() || session_->rebuilding() || views_->busy(); }

const pelt::Image& MainWindow::depth() const {
    static const pelt::Image none;
    return depth_ ? *depth_ : none;
}

bool MainWindow::openFile(const QString& path) {
    // Only what is known at once is checked here: the session reads the file (photo, depth, lights,
    // hairs) on a worker, the one place it is read, and reports a failure through openFailed.
    const QFileInfo info(path);
    const bool project = pelt::is_project_path(native(path));
    if (!info.isFile()) {
        reportError(tr("%1: %2").arg(QDir::toNativeSeparators(path), info.exists() ? tr("is not a file") : tr("file not found")),
                    project ? tr("The project could not be opened.") : tr("The photo could not be opened."));
        return false;
    }
    openingPath_ = path;
    lastDir_ = info.absolutePath();
    statusBar()->showMessage(tr("Opening %1…").arg(QDir::toNativeSeparators(path)));
    // The document to paint, or its autosave if the artist recovers it.
    if (!(project && offerRecovery(path))) session_->open(path);
    return true;
}

void MainWindow::showDocument() {
    if (!openingPath_.isEmpty()) photoPath_ = openingPath_;
    openingPath_.clear();
    const pelt::Image& photo = session_->photo();
    photoView_->setImage(to_qimage(session_->picture()));
    // The old depth belongs to the old document: neither shown nor exported any more.
    depth_.reset();
    depthSeconds_ = 0;
    shaded_ = {};
    for (ImageView* v : std::initializer_list<ImageView*>{shadedView_, skewedView_}) {
        v->setImage({});
        v->setPlaceholderText(tr("Computing depth…"));
    }
    {
        const QSignalBlocker block(panel_);  // the document's settings, not an edit of them
        panel_->setSettings(session_->document().depth);
    }
    sizeLabel_->setText(tr("%1 × %2 px").arg(photo.width()).arg(photo.height()));
    statusBar()->showMessage(tr("Opened %1").arg(QDir::toNativeSeparators(photoPath_)), 5000);
    addRecent(photoPath_);
    central_->setCurrentWidget(tabs_);
    requestDepthViews();
}

void MainWindow::requestDepthViews() {
    if (!session_->hasDocument()) return;
    // The views share the session's depth and photo (kept alive with what they were grown from).
    const std::shared_ptr<const Growth> g = session_->growth();
    if (depth_ && *depth_ == g->scene.depth.depth) {  // the hairs changed, not the depth
        showDepthLabel();
        return;
    }
    views_->request(std::shared_ptr<const pelt::Image>(g, &g->scene.depth.depth), std::shared_ptr<const pelt::Image>(g, &g->scene.photo));
    depthLabel_->setText(tr("Computing depth…"));
}

QString MainWindow::shortcutsHelp() const {
    return tr("<table>"
              "<tr><td><b>Ctrl+O</b></td><td>Open a photo or project</td></tr>"
              "<tr><td><b>Ctrl+S</b>, <b>Ctrl+Shift+S</b></td><td>Save, Save As (.pelt)</td></tr>"
              "<tr><td><b>Ctrl+Z</b>, <b>Ctrl+Shift+Z</b></td><td>Undo, Redo</td></tr>"
              "<tr><td><b>B</b> (or <b>G</b>), <b>C</b>, <b>E</b></td><td>Grow brush, comb, erase (a pen's eraser end erases)</td></tr>"
              "<tr><td><b>I</b></td><td>Eyedropper: the brush's colour from the photo</td></tr>"
              "<tr><td><b>V</b></td><td>Select a stroke to edit its parameters; <b>Esc</b> deselects, <b>Delete</b> deletes it</td></tr>"
              "<tr><td><b>Esc</b></td><td>While a stroke grows: cancel it</td></tr>"
              "<tr><td><b>M</b>, <b>Shift+M</b></td><td>Matte brush, matte eraser: where the layer's fur may grow</td></tr>"
              "<tr><td><b>S</b></td><td>Smart matte: drag a box around the object</td></tr>"
              "<tr><td><b>H</b>, <b>Shift+H</b></td><td>Holdout brush and eraser: what lies in front of the fur (no fur over it, no shadow on it)</td></tr>"
              "<tr><td><b>Shift+S</b></td><td>Smart holdout: drag a box around the object in front of the fur</td></tr>"
              "<tr><td><b>L</b>, <b>D</b></td><td>Length map, density map: paint toward the brush's map value</td></tr>"
              "<tr><td><b>P</b>, <b>Shift+P</b>, <b>O</b></td><td>Pull, push, smooth the depth</td></tr>"
              "<tr><td><b>\\</b></td><td>Before/after: the photo alone, and back</td></tr>"
              "<tr><td><b>[</b>, <b>]</b>, <b>Shift-drag</b></td><td>Brush smaller, larger</td></tr>"
              "<tr><td><b>Wheel</b>, <b>=</b> or <b>+</b>, <b>-</b> (keypad too)</td><td>Zoom in, out</td></tr>"
              "<tr><td><b>Space-drag</b>, <b>middle button</b></td><td>Pan</td></tr>"
              "<tr><td><b>F</b>, <b>Ctrl+0</b></td><td>Fit to window</td></tr>"
              "<tr><td><b>1</b></td><td>100 %</td></tr>"
              "<tr><td><b>Ctrl+1</b> .. <b>Ctrl+4</b></td><td>Paint, photo, shaded depth, skewed 3D</td></tr>"
              "<tr><td><b>Ctrl+E</b>, <b>Ctrl+Shift+E</b></td><td>Export depth EXR, shaded PNG</td></tr>"
              "<tr><td><b>Ctrl+Q</b></td><td>Quit</td></tr>"
              "</table>");
}

void MainWindow::addRecent(const QString& path) {
    QSettings settings;
    QStringList recent = settings.value("recentFiles").toStringList();
    const QString abs = QFileInfo(path).absoluteFilePath();
    recent.removeAll(abs);
    recent.prepend(abs);
    while (recent.size() > 10) recent.removeLast();
    settings.setValue("recentFiles", recent);
}

void MainWindow::removeRecent(const QString& path) {
    QSettings settings;
    QStringList recent = settings.value("recentFiles").toStringList();
    recent.removeAll(QFileInfo(path).absoluteFilePath());
    settings.setValue("recentFiles", recent);
}

void MainWindow::fillRecentMenu() {
    recentMenu_->clear();
    const QStringList recent = QSettings().value("recentFiles").toStringList();
    for (const QString& f : recent)
        recentMenu_->addAction(QDir::toNativeSeparators(f), this, [this, f] { openFile(f); });
    if (recent.isEmpty()) recentMenu_->addAction(tr("(none yet)"))->setEnabled(false);
}

QWidget* MainWindow::centralView() const { return central_->currentWidget(); }

QString MainWindow::autosaveFolder() { return QStandardPaths::writableLocation(QStandardPaths::AppDataLocation) + "/autosave"; }

QString MainWindow::autosaveTarget() const {
    // A project autosaves beside itself; a photo not yet saved as a project, or a project in a
    // folder this user cannot write (an installed or shared examples folder), in Pelt's data
    // folder: no lock or autosave file is ever left among someone else's files.
    const QString project = session_->projectPath();
    if (!project.isEmpty() && QFileInfo(QFileInfo(project).absolutePath()).isWritable()) return project;
    const QString dir = autosaveFolder();
    QDir().mkpath(dir);
    return dir + "/" + QFileInfo(project.isEmpty() ? photoPath_ : project).completeBaseName() + ".pelt";
}

std::vector<pelt::RecoverableSession> MainWindow::recoverableSessions() const {
    std::vector<std::string> recent;
    for (const QString& f : QSettings().value("recentFiles").toStringList()) recent.push_back(native(f));
    return pelt::find_recoverable_sessions(recent, native(autosaveFolder()));
}

bool MainWindow::recoverSession(const pelt::RecoverableSession& s) {
    const QString project = QString::fromStdString(s.project_path);
    if (s.offer.project_exists) {
        // A saved project: opened with its autosave adopted, as if its recovery box was answered.
        recoverWithoutAsking_ = true;
        const bool ok = openFile(project);
        recoverWithoutAsking_ = false;
        return ok;
    }
    // A photo never saved: its autosave is a whole project; it is opened as the unsaved photo it
    // stands for (Save asks where), and goes on autosaving to the same place.
    const QString autosave = QString::fromStdString(s.offer.autosave_path);
    if (!openFile(autosave)) return false;
    const QString stands_for = QFileInfo(project).absolutePath() + "/" + QFileInfo(project).completeBaseName();
    connect(session_, &PaintSession::opened, this, [this, stands_for, autosave] {
        removeRecent(autosave);  // the autosave is not a file of the artist's
        session_->adoptRecovered(QString());
        photoPath_ = stands_for;
        updateTitle();
        startAutosave();
        statusBar()->showMessage(tr("Recovered the unsaved work on %1: save it as a project to keep it").arg(QFileInfo(stands_for).fileName()), 8000);
    }, Qt::SingleShotConnection);
    return true;
}

void MainWindow::discardSession(const pelt::RecoverableSession& s) {
    try {
        if (!pelt::discard_autosave(s.project_path))
            statusBar()->showMessage(tr("Kept the autosave of %1: another session has the project open")
                                         .arg(QDir::toNativeSeparators(QString::fromStdString(s.project_path))), 8000);
    } catch (const std::exception& e) {
        reportError(QString::fromStdString(e.what()), tr("The autosave was not discarded."));
    }
}

void MainWindow::offerStartupRecovery() {
    const std::vector<pelt::RecoverableSession> sessions = recoverableSessions();
    if (sessions.empty()) return;
    QDialog dialog(this);
    dialog.setObjectName("recoveryDialog");
    dialog.setWindowTitle(tr("Recover unsaved work"));
    auto* layout = new QVBoxLayout(&dialog);
    auto* intro = new QLabel(tr("Pelt did not end normally last time. These sessions have work that was autosaved but never "
                                "saved:"), &dialog);
    intro->setWordWrap(true);
    layout->addWidget(intro);
    auto* list = new QListWidget(&dialog);
    list->setObjectName("recoveryList");
    list->setIconSize(QSize(96, 96));
    for (const pelt::RecoverableSession& s : sessions) {
        const QFileInfo project(QString::fromStdString(s.project_path));
        const QDateTime when = QFileInfo(QString::fromStdString(s.offer.autosave_path)).lastModified();
        const QString what = s.offer.project_exists ? tr("%1 (project in %2)").arg(project.fileName(), QDir::toNativeSeparators(project.absolutePath()))
                                                    : tr("%1 (a photo never saved as a project)").arg(project.completeBaseName());
        auto* item = new QListWidgetItem(tr("%1\nautosaved %2").arg(what, QLocale().toString(when, QLocale::ShortFormat)), list);
        item->setIcon(project_icon(QString::fromStdString(s.offer.autosave_path)));
    }
    list->setCurrentRow(0);
    layout->addWidget(list);
    auto* buttons = new QDialogButtonBox(&dialog);
    QPushButton* recover = buttons->addButton(tr("Recover"), QDialogButtonBox::AcceptRole);
    recover->setObjectName("recoverButton");
    QPushButton* discard = buttons->addButton(tr("Discard"), QDialogButtonBox::DestructiveRole);
    discard->setObjectName("discardButton");
    buttons->addButton(tr("Not now"), QDialogButtonBox::RejectRole);
    layout->addWidget(buttons);
    connect(recover, &QPushButton::clicked, &dialog, &QDialog::accept);
    connect(buttons, &QDialogButtonBox::rejected, &dialog, &QDialog::reject);
    std::vector<pelt::RecoverableSession> left = sessions;
    connect(discard, &QPushButton::clicked, &dialog, [&] {
        const int row = list->currentRow();
        if (row < 0) return;
        discardSession(left[std::size_t(row)]);
        left.erase(left.begin() + row);
        delete list->takeItem(row);
        if (left.empty()) dialog.reject();
    });
    if (dialog.exec() != QDialog::Accepted || list->currentRow() < 0) return;
    recoverSession(left[std::size_t(list->currentRow())]);
}

void MainWindow::startAutosave() {
    autosaver_.reset();
    lock_.reset();
    readOnlyBy_.clear();
    if (!session_->hasDocument()) {
        updateTitle();
        return;
    }
    const std::string target = native(autosaveTarget());
    try {
        lock_ = std::make_unique<pelt::SessionLock>(target);
    } catch (const std::exception& e) {
        // A lock that cannot be taken (a planted link, a folder nobody may write): no autosave,
        // which would go unguarded beside it, and the artist is told why.
        lock_.reset();
        statusBar()->showMessage(tr("Autosave is off: %1").arg(QString::fromStdString(e.what())));
        updateTitle();
        return;
    }
    if (!lock_->held()) {
        // Someone else's session has it (or left it where this user may not replace it): the
        // project opens read-only here, Save asks for another name, and nothing autosaves.
        const pelt::LockOwner& who = lock_->previous_owner();
        const bool running = lock_->state() == pelt::LockState::HeldElsewhere;
        readOnlyBy_ = QString::fromStdString(who.describe());
        lock_.reset();
        statusBar()->showMessage(
            tr("Opened read-only: %1 %2. Save As keeps your changes under another name.")
                .arg(readOnlyBy_, running ? tr("is editing it") : tr("left its lock after a crash, which only they can clear")));
        updateTitle();
        return;
    }
    const int seconds = QSettings().value("autosave/intervalSeconds", 60).toInt();
    autosaver_ = std::make_unique<pelt::Autosaver>(target, std::chrono::milliseconds(std::max(1, seconds) * 1000));
    if (session_->isModified()) autosaver_->update(session_->documentToSave());
    updateTitle();
}

bool MainWindow::askToRecover(const QString& path, const pelt::RecoveryOffer& offer) {
    QMessageBox box(QMessageBox::Question, tr("Pelt"), tr("Recover unsaved work?"), QMessageBox::NoButton, this);
    box.setInformativeText(tr("%1 has an autosave newer than the file%2. Open the autosave (and save it over the project "
                              "when you are happy), or open the project as it was saved?")
                               .arg(QFileInfo(path).fileName(), offer.crashed ? tr(", left by a session that did not end normally") : QString()));
    QPushButton* recover = box.addButton(tr("Recover autosave"), QMessageBox::AcceptRole);
    box.addButton(tr("Open saved project"), QMessageBox::RejectRole);
    box.exec();
    return box.clickedButton() == static_cast<QAbstractButton*>(recover);
}

bool MainWindow::offerRecovery(const QString& path) {
    const pelt::RecoveryOffer offer = pelt::find_recovery(native(path));
    if (!offer.available || (!errorDialogs_ && !recoverWithoutAsking_)) return false;
    if (!recoverWithoutAsking_ && !askToRecover(path, offer)) {
        try {
            pelt::discard_autosave(native(path));  // removes nothing another session holds
        } catch (const std::exception& e) {
            reportError(QString::fromStdString(e.what()), tr("The autosave was not discarded."));
        }
        return false;
    }
    pendingRecovery_ = path;
    connect(session_, &PaintSession::opened, this, [this] {
        if (pendingRecovery_.isEmpty()) return;
        session_->adoptRecovered(pendingRecovery_);
        pendingRecovery_.clear();
        updateTitle();
        startAutosave();
    }, Qt::SingleShotConnection);
    session_->open(QString::fromStdString(offer.autosave_path));
    return true;
}

void MainWindow::closeEvent(QCloseEvent* event) {
    // A save under way: the window closes when it has ended (its file whole on disk).
    if (session_->saving()) {
        closeAfterSave_ = true;
        statusBar()->showMessage(tr("Saving\u2026 Pelt closes when the project is saved"));
        event->ignore();
        return;
    }
    if (session_->isModified() && errorDialogs_) {
        const auto answer = QMessageBox::question(this, tr("Pelt"), tr("Save the changes to %1 before closing?")
                                                                     .arg(QFileInfo(autosaveTarget()).fileName()),
                                                  QMessageBox::Save | QMessageBox::Discard | QMessageBox::Cancel, QMessageBox::Save);
        if (answer == QMessageBox::Cancel) {
            event->ignore();
            return;
        }
        if (answer == QMessageBox::Save) {
            save(false);
            if (session_->saving()) {  // closes once saved (saveFinished)
                closeAfterSave_ = true;
                statusBar()->showMessage(tr("Saving\u2026 Pelt closes when the project is saved"));
                event->ignore();
                return;
            }
            if (session_->isModified()) {  // the save failed or was cancelled: keep the window
                event->ignore();
                return;
            }
        }
    }
    // A normal end: the autosave and the lock go (the work is saved, or the artist discarded it).
    if (autosaver_) autosaver_->discard();
    autosaver_.reset();
    lock_.reset();
    QSettings settings;
    settings.setValue("window/geometry", saveGeometry());
    settings.setValue("window/state", saveState());
    event->accept();
}

QDockWidget* MainWindow::addPanel(QWidget* panel, const QString& name, const QString& title) {
    panel->setObjectName(name == "history" ? name : name + "Panel");
    auto* dock = new QDockWidget(title, this);
    dock->setObjectName(name + "Dock");  // lets saveState() name it
    dock->setWidget(panel);
    addDockWidget(Qt::RightDockWidgetArea, dock);
    return dock;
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
    session_->waitForSave();
    startSaving(path);
    session_->waitForSave();
    return !lastSaveFailed_;
}

void MainWindow::startSaving(const QString& path) {
    try {
        session_->startSave(path);
    } catch (const std::exception& e) {
        lastSaveFailed_ = true;
        reportError(QString::fromStdString(e.what()), tr("The project could not be saved; the file on disk is unchanged."));
    }
}

void MainWindow::saveFinished(const QString& path) {
    lastSaveFailed_ = false;
    statusBar()->showMessage(tr("Saved %1").arg(QDir::toNativeSeparators(path)), 5000);
    addRecent(path);
    // Saved: the autosave is stale; it follows the project to its (maybe new) place.
    if (autosaver_) autosaver_->discard();
    startAutosave();
    updateTitle();
    if (closeAfterSave_ && !session_->saving()) {
        closeAfterSave_ = false;
        if (!session_->isModified()) close();
        else statusBar()->showMessage(tr("Saved %1, but it changed while saving: save again or close").arg(QFileInfo(path).fileName()), 8000);
    }
}

void MainWindow::save(bool choosePath) {
    if (!session_->hasDocument()) return;
    QString path = session_->projectPath();
    // Read-only (another session has the project): saving over it would destroy their work.
    if (!readOnlyBy_.isEmpty() && !choosePath && !path.isEmpty()) {
        statusBar()->showMessage(tr("%1 is editing %2: save your changes under another name").arg(readOnlyBy_, QFileInfo(path).fileName()), 8000);
        choosePath = true;
    }
    if (choosePath || path.isEmpty()) {
        const QString base = QFileInfo(photoPath_).completeBaseName() + ".pelt";
        path = QFileDialog::getSaveFileName(this, tr("Save Project"), QDir(lastDir_).filePath(base), tr("Pelt projects (*.pelt)"));
        if (path.isEmpty()) return;
        if (QFileInfo(path).suffix().compare("pelt", Qt::CaseInsensitive) != 0) path += ".pelt";
    }
    startSaving(path);
}

void MainWindow::updateStrands() {
    if (tabs_->currentWidget() != strandsView_ || !session_->hasDocument() || strandsWatcher_.isRunning()) return;
    const pelt::Image& photo = session_->photo();
    const std::string key = session_->document().photo + "#" + std::to_string(photo.width()) + "x" + std::to_string(photo.height());
    if (key == strandsKey_ || photo.empty()) return;
    strandsKey_ = key;
    strandsWatcher_.setFuture(QtConcurrent::run([photo = photo]() {
        try {
            return pelt::app::to_qimage(pelt::orientation_picture(pelt::estimate_orientation(photo)));
        } catch (const std::exception&) {
            return QImage();  // out of memory on a huge photo: the tab stays empty
        }
    }));
}

void MainWindow::updateTitle() {
    const QString name = session_->projectPath().isEmpty() ? QFileInfo(photoPath_).fileName() : QFileInfo(session_->projectPath()).fileName();
    const QString shown = readOnlyBy_.isEmpty() ? name : tr("%1 (read-only)").arg(name);
    setWindowTitle(name.isEmpty() ? tr("Pelt") : tr("%1[*] — Pelt").arg(shown));
    setWindowModified(session_->isModified());
}

void MainWindow::showDepth(const DepthViewsOutput& out) {
    depth_ = out.depth;
    shaded_ = out.shaded;
    maxDepth_ = out.maxDepth;
    shadedView_->setImage(out.shadedView);
    skewedView_->setSurface(*out.depth, out.photo, out.skewedView);
    showDepthLabel();
    updateActions();
    emit depthUpdated();
}

void MainWindow::showDepthLabel() {
    // The time of the estimate shown: an edit that keeps the depth reuses it (0 s of its own).
    if (session_->depthSeconds() > 0) depthSeconds_ = session_->depthSeconds();
    const double seconds = depthSeconds_;
    const QString relief = tr("relief 0–%1 px").arg(double(maxDepth_), 0, 'f', 1);
    depthLabel_->setText(seconds > 0 ? tr("Depth %1 s · %2").arg(seconds, 0, 'f', seconds < 10 ? 2 : 1).arg(relief) : tr("Depth · %1").arg(relief));
}

bool MainWindow::exportDepthExr(const QString& path) {
    if (!depth_) return false;
    try {
        pelt::write_exr_plane(native(path), *depth_, "Z");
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

bool MainWindow::exportGroomUsd(const QString& path) {
    if (!session_->hasDocument()) return false;
    if (session_->groom().size() == 0) {
        reportError(tr("There are no hairs to export yet: paint some fur first."), tr("The groom could not be exported."));
        return false;
    }
    try {
        pelt::UsdExportOptions o;
        const QString source = session_->sourcePath();
        o.photo_name = QFileInfo(source).fileName().toStdString();
        if (!session_->projectPath().isEmpty()) o.photo_name += ":" + session_->document().photo;
        const pelt::Image& photo = session_->photo();
        pelt::write_usd_file(native(path), session_->groom(), session_->document(), photo.width(), photo.height(), o);
    } catch (const std::exception& e) {
        reportError(QString::fromStdString(e.what()), tr("The groom could not be exported."));
        return false;
    }
    statusBar()->showMessage(tr("Exported %1 hairs to %2").arg(qulonglong(session_->groom().size())).arg(QDir::toNativeSeparators(path)), 5000);
    return true;
}

void MainWindow::chooseAndExportUsd() {
    const QString base = QFileInfo(session_->sourcePath()).completeBaseName() + "_groom.usda";
    QString path = QFileDialog::getSaveFileName(this, tr("Export Groom as USD"), QDir(lastDir_).filePath(base), tr("USD text (*.usda)"));
    if (path.isEmpty()) return;
    if (QFileInfo(path).suffix().compare("usda", Qt::CaseInsensitive) != 0) path += ".usda";
    lastDir_ = QFileInfo(path).absolutePath();
    exportGroomUsd(path);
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
    // Without a document (the start page) there is nothing to paint, render or view.
    const bool doc = session_->hasDocument();
    if (saveAction_) {
        saveAction_->setEnabled(doc);
        saveAsAction_->setEnabled(doc);
    }
    if (toolGroup_) toolGroup_->setEnabled(doc);
    for (QAction* a : documentActions_) a->setEnabled(doc);
    for (QWidget* w : std::initializer_list<QWidget*>{brushPanel_, layersPanel_, lightsPanel_, renderPanel_, panel_})
        if (w) w->setEnabled(doc);
    exportDepthAction_->setEnabled(depth_ != nullptr);
    exportShadedAction_->setEnabled(!shaded_.empty());
    exportUsdAction_->setEnabled(doc);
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
