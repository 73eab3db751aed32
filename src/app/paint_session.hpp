// The document being painted: its photo, depth and lights (a pelt::Scene), the hairs of every
// committed stroke, the hairs of the stroke under the brush, and the undo history.
//
// Nothing slow runs on the caller's (UI) thread: opening a photo or project (depth, lights, the
// whole groom) and growing the stroke being drawn run on worker threads; results come back as
// signals. A committed stroke's hairs are exactly the hairs its live preview last grew for its
// final points, so undo removes exactly them and redo brings the same hairs back.
#pragma once

#include <QElapsedTimer>
#include <QFutureWatcher>
#include <QObject>
#include <QPointF>
#include <QString>
#include <QUndoStack>

#include <atomic>
#include <memory>
#include <mutex>
#include <optional>

#include "pelt/document.hpp"
#include "pelt/groom.hpp"
#include "pelt/image_edit.hpp"
#include "pelt/lighting.hpp"
#include "pelt/parallel.hpp"
#include "pelt/pipeline.hpp"

namespace pelt::app {

// Everything the groom of one document reads, built once per opened document and then shared,
// unchanged, with the worker threads.
struct Growth {
    Scene scene;
    LightRig lights;
    Image shading;                  // diffuse shading of the lights, for the colour picker
    std::vector<Image> albedo;      // the photo's albedo per layer (attach_albedo), for photo_colour
    std::unique_ptr<Surface> surface;
    std::vector<LayerMaps> maps;    // one per layer, with the albedo attached
};

class PaintSession : public QObject {
    Q_OBJECT
public:
    explicit PaintSession(QObject* parent = nullptr);
    ~PaintSession() override;

    // Starts opening a photo (a new document with one strokes layer) or a .pelt project on a
    // worker thread; opened() or openFailed() follows. The current document stays until then.
    void open(const QString& path);
    bool loading() const { return loading_; }

    // Saves the document as a project (pelt::save_project: temporary file, backup, verify) with
    // the renderer's pictures of its layers. On a worker, from a snapshot of the document, its
    // scene and its hairs taken now: the window and the editing go on meanwhile, saveProgress()
    // reports and saved() or saveFailed() follows (on failure the file on disk is what it was). A
    // save asked for while one runs is coalesced: it starts when that one ends, with the document
    // as it is then (the last path asked for wins). The document counts as saved (clean) only if
    // nothing changed since its snapshot.
    void startSave(const QString& path);
    bool saving() const { return saving_; }
    QString savingPath() const { return saveJob_ ? saveJob_->path : QString(); }
    // Waits for the running save and any coalesced one (quitting, tests).
    void waitForSave();
    // startSave and waitForSave; throws the save's error. For callers that must know the outcome
    // before going on.
    void saveAs(const QString& path);
    const QString& projectPath() const { return projectPath_; }
    // The file the document stands for: its project once saved, else the photo or document it was
    // opened from (where export dialogs start, and the name they offer).
    QString sourcePath() const { return projectPath_.isEmpty() ? openedPath_ : projectPath_; }

    bool hasDocument() const { return growth_ != nullptr; }
    const Document& document() const { return doc_; }
    // The document as a save writes it: with the app's state that is no step in the history (the
    // brush radius, under extra["app"], read back when the project opens).
    Document documentToSave() const;
    const Image& photo() const;
    // What the Photo tab shows: a project's merged picture as saved (the photo with its fur), or
    // the photo.
    const Image& picture() const { return picture_.empty() ? photo() : picture_; }
    // The depth the hairs grow on: the estimate with the document's depth edits, over the layers'
    // region; what every depth view shows and "Export depth" writes.
    const Image& depth() const;
    // Seconds the last depth estimate took (0: reused or from the project's cache).
    double depthSeconds() const { return growth_ ? growth_->scene.depth_seconds : 0.0; }
    // True from an edit of the depth, lights or layers until its depth and hairs are in.
    bool rebuilding() const { return rebuildPending_ || rebuildWatcher_.isRunning(); }
    const LightRig& lights() const;
    const Groom& groom() const { return groom_; }          // every committed stroke's hairs
    // What the groom was grown from (photo, depth, mattes), shared: kept alive by a render job.
    std::shared_ptr<const Growth> growth() const { return growth_; }
    // A layer's images as loaded (null if it has none): its matte, its holdout (what lies in
    // front of its fur), its length and density maps.
    enum class LayerImage { Matte, Holdout, Length, Density };
    const Image* layerImage(int layer, LayerImage which) const;
    const Groom& liveHairs() const { return live_; }       // the stroke being drawn
    std::size_t livePoints() const { return livePoints_; } // stroke points liveHairs() was grown from
    // Changes whenever liveHairs() is replaced rather than extended (hairs appended at its end).
    std::uint64_t liveSerial() const { return liveSerial_; }
    // Changes whenever groom() is replaced rather than extended or shortened (a stroke's hairs
    // appended at its end, or those last hairs removed by an undo, keep the serial: the canvas
    // then draws only the new hairs, or shortens its buffers).
    std::uint64_t groomSerial() const { return groomSerial_; }
    QUndoStack* undoStack() { return &undo_; }
    // Unsaved changes: edits since the last save, or a document recovered from an autosave.
    bool isModified() const { return recovered_ || !undo_.isClean(); }
    // After opening an autosave for recovery: save to `path` from now on, and count as modified.
    void adoptRecovered(const QString& projectPath);

    // The brush: parameters and radius (image pixels) of the next stroke, on layer `layer()`.
    // The parameters are the active layer's defaults (saved with the document; a fill layer's
    // fur grows with them): setBrush changes both as one undoable step named `what`, and
    // consecutive changes of the same kind (one slider dragged) merge into one step. brush()
    // changes the next stroke only, outside the history (scripts, tests).
    HairParams& brush() { return brush_; }
    void setBrush(const HairParams& params, const QString& what);
    float brushRadius() const { return radius_; }
    void setBrushRadius(float r);
    // How much the next stroke's path is smoothed, 0 (as drawn) to 1 (Stroke::smoothing); a tool
    // setting like the radius.
    float smoothing() const { return smoothing_; }
    void setSmoothing(float s);
    int layer() const { return layer_; }

    // The tool of the next stroke: grow adds hairs, comb redirects the layer's hairs under the
    // brush along the stroke, erase removes them.
    void setTool(Tool tool) {
        tool_ = tool;
        emit toolChanged();
    }
    Tool tool() const { return tool_; }
    // Which way the next grow stroke's hairs run: along the stroke, or along the strands the photo
    // shows under it (Stroke::direction). A tool setting like the radius.
    void setStrokeDirection(StrokeDirection d) {
        if (d == direction_) return;
        direction_ = d;
        emit brushChanged();
    }
    StrokeDirection strokeDirection() const { return direction_; }
    // While a comb or erase stroke is drawn, liveHairs() holds the whole groom as it will be
    // (drawn instead of groom()); for grow it holds the stroke's new hairs only.
    bool liveReplacesGroom() const { return (stroking_ || finishing_) && stroke_.tool != Tool::Grow; }

    // A stroke, in image pixels with pressure in [0, 1] and the pen's tilt (degrees from upright
    // toward x and y; a leaning pen lays the hair flatter); `tool` overrides tool() for this
    // stroke (a tablet's eraser end).
    void beginStroke(QPointF image, float pressure, std::optional<Tool> tool = std::nullopt, QPointF tilt = {});
    void extendStroke(QPointF image, float pressure, QPointF tilt = {});
    // Whether the pen's tilt is recorded with the stroke (on by default); off, every point is upright.
    void setUseTilt(bool on) { useTilt_ = on; }
    bool useTilt() const { return useTilt_; }
    void endStroke();
    bool stroking() const { return stroking_; }
    // True while a stroke's hairs are being grown or a finished stroke waits to be committed.
    bool busy() const;
    // True while the stroke under the brush is being grown on a worker.
    bool growing() const { return liveWatcher_.isRunning(); }
    // The running growth's progress (0 to 1) and how long it has run (s); 0 when none runs.
    float growthProgress() const;
    double growthSeconds() const;
    // Drops the stroke being drawn or finishing (its running growth is cancelled; nothing of it is
    // committed). False if there is none.
    bool cancelStroke();
    // The most hairs the document may hold (every layer); a stroke that would pass it is refused
    // before it grows (growthRefused), and a big brush says so when its stroke begins (notice).
    void setHairBudget(std::uint64_t hairs) { hairBudget_ = std::max<std::uint64_t>(1, hairs); }
    std::uint64_t hairBudget() const { return hairBudget_; }

    // The depth settings, as an undoable edit (a drag merges into one step); the depth and every
    // hair are recomputed on a worker, then groomChanged and rebuilt follow.
    void setDepthSettings(const DepthSettings& settings);

    // Layers: a new list (and the active layer) as one undoable edit named `what`; the hairs are
    // regrown on a worker. Strokes go to the active layer.
    void editLayers(std::vector<Layer> layers, int active, const QString& what);
    void setActiveLayer(int layer);
    // The render samples per pixel the document keeps (the Render panel's), saved with it; not a
    // step in the history.
    void setRenderSamples(int samples);
    void setRenderMatchPlate(bool on);  // the document's render.match_plate (pelt/plate.hpp)
    void setRenderNoiseThreshold(double share);  // the document's render.noise_threshold (adaptive sampling)
    // Eyedropper: the brush's colours from the photo at `image` (averaged over 3 x 3 pixels): its
    // tip colour becomes the photo's albedo there (the photo under the scene's lights), the root
    // keeps its darkening, and the brush stops taking colour from the photo. False off the photo.
    bool pickColour(QPointF image);
    // Matte and holdout brushes and erasers: where the active layer may grow (its matte), or what
    // lies in front of its fur (its holdout: the fur is not drawn there and casts no shadow),
    // painted along `points` (image pixels) with a soft brush of `radius`. A layer without a matte
    // starts from none (the brush) or from everywhere (the eraser); without a holdout, from none.
    // Stored in the document (a 16-bit PNG, embedded; a project keeps it as its matte or holdout
    // entry); one undoable step; the hairs are regrown.
    void paintMatte(const std::vector<QPointF>& points, float radius, bool erase, LayerImage target = LayerImage::Matte);
    // The modulation brush: the active layer's length or density map painted toward `value`
    // (0..1: the share of the layer's length or density there); like the matte brush otherwise.
    void paintMap(const std::vector<QPointF>& points, float radius, LayerImage target, float value);
    float mapValue() const { return mapValue_; }
    void setMapValue(float v) { mapValue_ = std::clamp(v, 0.0f, 1.0f); }
    // Smart matte: the object inside `box` (image pixels) cut from its background by GrabCut
    // (cv::grabCut, 5 iterations) on a worker, becoming the active layer's matte or holdout (one
    // undoable step); refine it with the brush. smartMatteDone() follows (false: nothing found).
    void smartMatte(QRectF box, LayerImage target = LayerImage::Matte);
    // Depth sculpting where the luminance assumption fails: pull raises the surface under the
    // brush (a quarter of the radius at its centre, per stroke), push lowers it, smooth evens it.
    // The edits are the document's depth_edits (an offset added to the estimate), so changing
    // the depth settings later keeps them; one undoable step; depth and hairs regrown.
    using Sculpt = SculptMode;  // pelt/image_edit.hpp
    void sculptDepth(const std::vector<QPointF>& points, float radius, Sculpt mode);
    LayerImage smartMatteTarget() const { return smartTarget_; }  // of the last smartMatte()
    // The light settings, as one undoable edit; lights and hairs are recomputed on a worker.
    void setLightSettings(const LightSettings& settings, const QString& what);

    // Stroke selection (the Select tool), on the active layer: the grow stroke whose path passes
    // nearest `image`, within its brush radius (the latest of equals); -1 and no selection if
    // none. selectionChanged() follows any change.
    int selectStrokeAt(QPointF image);
    void selectStroke(int index);  // -1: none
    int selectedStroke() const;    // index in the active layer's strokes, or -1
    const Stroke* selectedStrokeData() const;
    // The selected stroke with other hair parameters or radius: one undoable step named `what`
    // (changes of the same kind in a row merge); its hairs are grown again, the other strokes'
    // hairs stay the same (each stroke owns its seed).
    void editSelectedStroke(const HairParams& params, float radius, float smoothing, const QString& what);
    void deleteSelectedStroke();

    // Used by the undo commands.
    void applyLights(const LightSettings& settings);
    void applyDepthEdits(const std::string& edits);
    void applyLayers(const std::vector<Layer>& layers, int active);
    void applyDepth(const DepthSettings& settings);
    void applyBrush(int layer, const HairParams& params);
    void applyStroke(int layer, int index, const Stroke& stroke);
    void addStrokeHairs(int layer, const Stroke& stroke, const Groom& hairs);
    void setStrokeGroom(int layer, const Stroke* stroke, const Groom& groom);  // comb/erase: whole groom
    void removeLastStroke(int layer);

signals:
    void opened();                          // a new document: photo, depth, hairs
    void openFailed(const QString& message);
    void groomChanged();                    // committed hairs changed
    // Just before the committed hairs change (or the session goes), on the UI thread: a reader
    // on another thread (the canvas's upload worker) stops reading groom() before it returns.
    void groomAboutToChange();
    void liveHairsChanged();
    void strokeCommitted();
    void brushChanged();                    // the radius changed (keys, Shift-drag)
    void depthChanged(const pelt::DepthSettings& settings);  // by an edit, undo or redo
    void rebuilt();                         // the depth and hairs of a changed document are in
    void layersChanged();                   // the layer list or the active layer changed
    void smartMatteDone(bool found);
    void selectionChanged();                // the selected stroke, or its parameters, changed
    void toolChanged();                     // grow, comb or erase
    void notice(const QString& message);    // something the status bar should say
    void growthRefused(const QString& message);  // a stroke over the hair budget was dropped
    void saveProgress(float fraction);      // of the running save, 0-1
    void saved(const QString& path);        // a save finished: the project is on disk
    void saveFailed(const QString& path, const QString& message);  // the file on disk is as it was

private:
    struct Loaded;
    void startLiveGrowth();
    // relight: only the artist's added lights changed (LightMode::Both's manual lights), and the
    // hairs were current: the growth takes the new lights and the hairs stay as they are (an
    // added light changes no colour taken from the photo), instead of growing every hair again.
    void startRebuild(bool relight = false);
    void liveGrown();     // a live growth finished: take its hairs
    void afterGrowth();   // grow again if points came in meanwhile, or commit a finished stroke

    Document doc_;
    QString openedPath_;  // the file the document was opened from
    std::shared_ptr<const Growth> growth_;
    Groom groom_, live_;
    QUndoStack undo_;
    HairParams brush_;
    Tool tool_ = Tool::Grow;
    StrokeDirection direction_ = StrokeDirection::Stroke;
    // The photo's orientation field of one layer's matte, for a photo-direction stroke grown live
    // before the scene has it (the scene computes the same field once the stroke is in the
    // document): computed on the growth's worker the first time, kept for the growth it belongs to.
    struct OrientationCache {
        std::mutex m;
        std::weak_ptr<const Growth> growth;
        int layer = -1;
        std::shared_ptr<const Image> field;
    };
    std::shared_ptr<OrientationCache> orientation_ = std::make_shared<OrientationCache>();
    float radius_ = 16.0f;
    float smoothing_ = Stroke{}.smoothing;
    int layer_ = 0;
    QString projectPath_;
    bool loading_ = false;
    bool recovered_ = false;
    bool rebuildPending_ = false;

    Stroke stroke_;                      // the stroke being drawn
    bool stroking_ = false, finishing_ = false;
    std::size_t grownPoints_ = 0;        // points the running or last live growth used
    std::uint64_t startedGrowth_ = 0, consumedGrowth_ = 0;
    std::size_t livePoints_ = 0;
    std::uint64_t liveSerial_ = 0;
    std::uint64_t groomSerial_ = 0;
    bool runningFull_ = true;                            // the running growth replaces liveHairs()
    bool runningFinal_ = true, lastGrowthFinal_ = true;  // ... and is the stroke's final growth
    // The cells the live pieces of the stroke being drawn grew (GroomOptions::grown_cells); only
    // the one running growth at a time touches it.
    std::shared_ptr<std::vector<std::uint8_t>> liveCells_;
    QFutureWatcher<std::shared_ptr<Loaded>> openWatcher_;
    // The running save: its error message (empty when it succeeded), its progress, the undo index
    // its snapshot was taken at, and a save asked for meanwhile.
    struct SaveJob {
        QString path, error;
        std::exception_ptr failure;
        std::atomic<float> progress{0.0f};
        int undoIndex = 0;
        bool detached = false;  // another document was opened since: the file is written, nothing else
    };
    void finishSave();
    QFutureWatcher<void> saveWatcher_;
    std::shared_ptr<SaveJob> saveJob_;
    bool saving_ = false;
    QString pendingSave_;
    std::exception_ptr lastSaveFailure_;  // of the last save that finished, for saveAs
    // A live growth's result: the hairs, or why none grew (over the budget), or cancelled.
    struct LiveGrowth {
        Groom hairs;
        QString refused;
        bool cancelled = false;
    };
    QFutureWatcher<std::shared_ptr<LiveGrowth>> liveWatcher_;
    std::shared_ptr<TaskControl> liveControl_;  // of the running live growth
    std::shared_ptr<std::atomic<float>> liveProgress_ = std::make_shared<std::atomic<float>>(0.0f);
    QElapsedTimer growthClock_;
    void abandonStroke();
    std::uint64_t hairBudget_ = GroomOptions{}.max_hairs;
    void warnIfOverBudget();
    // A new press waits this long at most for the last stroke's final growth; past it the press
    // is refused with a notice.
    static constexpr int kWaitForFinishMs = 60;
    // What the canvas keeps per cubic segment of hair (its vertex and index buffers: 32 bytes per
    // ribbon vertex and index, 6 vertices a segment, 192 bytes, and the tip's), for the budget; and
    // its tiles of fur (at most 96 of 2 MB).
    static constexpr double kPreviewBytesPerSegment = 204.0;
    static constexpr std::uint64_t kPreviewTileBytes = 96ull << 21;
    QFutureWatcher<std::shared_ptr<Loaded>> rebuildWatcher_;
    std::shared_ptr<TaskControl> rebuildControl_;  // of the running rebuild, shared with its worker
    Image picture_;                                 // the opened project's merged picture
    QFutureWatcher<std::shared_ptr<Image>> matteWatcher_;
    void setLayerImage(const Image& plane, const QString& what, LayerImage target);
    float mapValue_ = 0.5f;
    LayerImage smartTarget_ = LayerImage::Matte;  // what the running smart matte sets
    void paintImage(const std::vector<QPointF>& points, float radius, LayerImage target, bool erase, float value);
    bool useTilt_ = true;
    int selected_ = -1;                  // selected stroke of layer selectedLayer_
    int selectedLayer_ = -1;
};

}  // namespace pelt::app
