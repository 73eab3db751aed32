// Pelt's main window: open a photo, see it with its depth views, tune the depth live, export.
#pragma once

#include <memory>
#include <vector>

#include <QFutureWatcher>
#include <QImage>
#include <QMainWindow>
#include <QTimer>

#include <vector>

#include "pelt/autosave.hpp"
#include <QString>

#include "pelt/image.hpp"

class QAction;
class QDockWidget;
class QActionGroup;
class QLabel;
class QMenu;
class QTabWidget;
class QStackedWidget;

namespace pelt {
class Autosaver;
class SessionLock;
}  // namespace pelt

namespace pelt::app {

class BrushPanel;
class StartPage;
class LayersPanel;
class LightsPanel;
class RenderPanel;
class HairCanvas;
class PaintSession;

class DepthPanel;
class DepthViews;
class ImageView;
class OrbitView;
struct DepthViewsOutput;

class MainWindow : public QMainWindow {
    Q_OBJECT
public:
    explicit MainWindow(QWidget* parent = nullptr);
    ~MainWindow() override;

    // Opens a photo or project, as File > Open and a dropped file do: the painting session reads
    // it, its depth and hairs on a worker (the window stays responsive; the status bar says so),
    // and the tabs show it when it is in. A missing file is refused at once (false); a file that
    // cannot be read is reported when the worker finds out (errorOccurred). Either way the
    // document shown before stays.
    bool openFile(const QString& path);
    // Write the depth shown now (EXR, one float channel Z) or its shaded view (PNG).
    bool exportDepthExr(const QString& path);
    bool exportShadedPng(const QString& path);
    // The committed hairs as USD text (.usda; pelt/usd_export.hpp), as pelt-cli groom --usd.
    bool exportGroomUsd(const QString& path);

    // Errors are always emitted as errorOccurred; with dialogs on (the default) they are also
    // shown in a message box. Tests turn dialogs off so nothing waits for a click.
    void setErrorDialogsEnabled(bool enabled) { errorDialogs_ = enabled; }

    ImageView* photoView() const { return photoView_; }
    ImageView* shadedView() const { return shadedView_; }
    OrbitView* skewedView() const { return skewedView_; }
    DepthPanel* depthPanel() const { return panel_; }
    BrushPanel* brushPanel() const { return brushPanel_; }
    LayersPanel* layersPanel() const { return layersPanel_; }
    LightsPanel* lightsPanel() const { return lightsPanel_; }
    RenderPanel* renderPanel() const { return renderPanel_; }
    PaintSession* session() const { return session_; }
    HairCanvas* canvas() const { return canvas_; }
    // Saves the document as a project at `path` (File > Save As without the dialog) and waits for
    // it (tests). Reports a failure as an error and returns false; the file on disk is then what
    // it was.
    bool saveProject(const QString& path);
    // Starts saving to `path` on a worker (PaintSession::startSave): the window goes on, the
    // status bar shows the progress, and saved() or a failure's message follows.
    void startSaving(const QString& path);
    // Who holds the open project's lock when another session (another process or user) has it
    // open: the window is then read-only (File > Save asks for another name, nothing autosaves).
    // Empty when this window holds the lock.
    QString readOnlyBy() const { return readOnlyBy_; }
    // Whether this window autosaves (it holds the project's lock).
    bool autosaving() const { return autosaver_ != nullptr; }
    // Whether this platform gives the canvas an OpenGL 3.3 core context.
    static bool openGlAvailable();
    QTabWidget* viewTabs() const { return tabs_; }
    StartPage* startPage() const { return startPage_; }
    // The start page until a file is opened, then the view tabs.
    QWidget* centralView() const;
    // The depth the depth tabs show (pixels, 1 channel): the session's, the one the hairs grow on
    // (its region and depth edits included); empty until the first document is in.
    const pelt::Image& depth() const;
    // True while a document is opening, its depth is being estimated again, or the views of it made.
    bool depthBusy() const;

    // Crash recovery at startup (docs/user-guide.md "Autosave and recovery"): the sessions an
    // earlier run left with unsaved work, saved projects (from the recent files) and photos never
    // saved alike, newest first.
    std::vector<pelt::RecoverableSession> recoverableSessions() const;
    // Opens one of them with its autosaved work (modified, to be saved), or drops its autosave.
    bool recoverSession(const pelt::RecoverableSession& session);
    void discardSession(const pelt::RecoverableSession& session);
    // Lists them in a dialog (photo or project, time, thumbnail) with Recover, Discard and Not now;
    // nothing when there are none. main() calls it when no file was named on the command line.
    void offerStartupRecovery();
    // Where a photo not yet saved as a project autosaves.
    static QString autosaveFolder();

signals:
    void depthUpdated();
    void errorOccurred(const QString& message);

protected:
    void dragEnterEvent(QDragEnterEvent* event) override;
    void dropEvent(QDropEvent* event) override;
    void closeEvent(QCloseEvent* event) override;

private:
    void buildViews();
    QDockWidget* buildDocks();
    void buildStatusBar();
    void connectDepth();
    void connectSession();
    void buildMenus(QDockWidget* dock);
    void buildFileMenu();
    void buildToolsMenu();
    void buildEditMenu();
    void buildViewMenu(QDockWidget* dock);
    void buildHelpMenu();
    void chooseAndOpen();
    void chooseAndExport(bool depth);
    void chooseAndExportUsd();
    void showDocument();                 // a document was opened
    void updateStrands();                // the Photo strands tab, when shown, for the photo open now
    void requestDepthViews();            // the session's depth changed (or a document came in)
    void showDepth(const DepthViewsOutput& out);
    void showDepthLabel();
    // `message` says what went wrong (and with which file); `headline` what could not be done.
    void reportError(const QString& message, const QString& headline);
    void updateActions();

    void save(bool choosePath);
    void saveFinished(const QString& path);  // a save ended well: status, recent files, autosave, title
    void updateTitle();
    QString shortcutsHelp() const;
    // A dock on the right holding `panel`, named NAMEDock (its panel NAMEPanel).
    QDockWidget* addPanel(QWidget* panel, const QString& name, const QString& title);
    void addRecent(const QString& path);
    void fillRecentMenu();
    QString autosaveTarget() const;
    void startAutosave();
    // Asks whether to recover a newer autosave of the project; true if it is being opened.
    bool offerRecovery(const QString& path);
    bool askToRecover(const QString& path, const pelt::RecoveryOffer& offer);  // the dialog: true to recover
    void removeRecent(const QString& path);
    bool recoverWithoutAsking_ = false;  // recoverSession: the artist chose already

    BrushPanel* brushPanel_ = nullptr;
    LayersPanel* layersPanel_ = nullptr;
    LightsPanel* lightsPanel_ = nullptr;
    RenderPanel* renderPanel_ = nullptr;
    QMenu* recentMenu_ = nullptr;
    std::vector<QDockWidget*> docks_;
    std::unique_ptr<pelt::Autosaver> autosaver_;
    std::unique_ptr<pelt::SessionLock> lock_;
    QString readOnlyBy_;
    // The Photo strands tab: the photo's orientation field (pelt-cli orientation's picture), made
    // on a worker when the tab is shown, once per photo.
    ImageView* strandsView_ = nullptr;
    QFutureWatcher<QImage> strandsWatcher_;
    std::string strandsKey_;  // who holds the project's lock when this window may not save over it
    QString pendingRecovery_;

    PaintSession* session_ = nullptr;
    HairCanvas* canvas_ = nullptr;   // null where OpenGL 3.3 is not available (offscreen tests)
    QLabel* hairsLabel_ = nullptr;
    QAction* saveAction_ = nullptr;
    QAction* saveAsAction_ = nullptr;
    ImageView* photoView_ = nullptr;
    ImageView* shadedView_ = nullptr;
    OrbitView* skewedView_ = nullptr;
    QTabWidget* tabs_ = nullptr;
    QStackedWidget* central_ = nullptr;
    StartPage* startPage_ = nullptr;
    DepthPanel* panel_ = nullptr;
    DepthViews* views_ = nullptr;
    QLabel* sizeLabel_ = nullptr;
    QLabel* depthLabel_ = nullptr;
    QAction* exportDepthAction_ = nullptr;
    QAction* exportShadedAction_ = nullptr;
    QAction* exportUsdAction_ = nullptr;
    QAction* cancelStrokeAction_ = nullptr;  // Esc while a stroke grows
    QActionGroup* toolGroup_ = nullptr;      // the tools: nothing to paint on without a document
    QList<QAction*> documentActions_;        // view actions that act on a document
    QTimer growthTimer_;                     // the status bar's word on a stroke that takes a while
    bool showingGrowth_ = false;

    QString photoPath_;    // the document shown: what the title, Save's suggestion and exports name
    QString openingPath_;  // the file being opened, until the session has it
    std::shared_ptr<const pelt::Image> depth_;  // what the depth views show (the session's depth)
    pelt::Image shaded_;  // linear, what Export shaded PNG writes
    float maxDepth_ = 0;  // of depth_, pixels
    double depthSeconds_ = 0;  // the last estimate of this document's depth took (0: from its cache)
    QString lastDir_;     // where the file dialogs start
    bool errorDialogs_ = true;
    bool closeAfterSave_ = false;  // the window was asked to close while a save ran
    bool lastSaveFailed_ = false;
};

}  // namespace pelt::app
