// The painting canvas: the photo with its hairs drawn live in OpenGL 3.3 core as camera-facing
// tapered ribbons, lit Kajiya-Kay style by the document's lights (roots darker than tips, thin
// hair made transparent instead of vanishing). Zoom with the wheel (or + and -), pan with the
// middle button or Space-drag, F fits, 1 shows 100 %. The left button paints with the grow brush;
// [ and ] or Shift-drag resize it; a tablet's pressure reaches the stroke.
#pragma once

#include <QOpenGLBuffer>
#include <QOpenGLFramebufferObject>
#include <QOpenGLFunctions_3_3_Core>
#include <QOpenGLShaderProgram>
#include <QOpenGLTexture>
#include <QOpenGLVertexArrayObject>
#include <QElapsedTimer>
#include <QFuture>
#include <QImage>
#include <QOpenGLWidget>
#include <QTimer>
#include <QVector3D>

#include <array>
#include <atomic>
#include <memory>
#include <vector>

#include "pelt/groom.hpp"

namespace pelt::app {

class PaintSession;

// What a canvas drag does when it does not paint fur (the fur brushes are PaintSession's Tool).
enum class CanvasTool {
    None,           // the fur brush (or the eyedropper) paints
    MatteBrush,     // a drag paints where the layer's fur may grow
    MatteEraser,    // ... where it may not
    SmartMatte,     // a dragged box around the object: GrabCut sets the matte
    HoldoutBrush,   // a drag paints what lies in front of the layer's fur (Layer::holdout)
    HoldoutEraser,
    SmartHoldout,   // a dragged box: GrabCut sets the holdout
    LengthMap,      // a drag paints the length map toward the map value
    DensityMap,
    PullDepth,      // depth sculpting
    PushDepth,
    SmoothDepth,
    Select,         // a click selects a stroke (Escape deselects, Delete deletes it)
};

// The one place that says how each canvas tool behaves.
struct CanvasToolInfo {
    enum class Gesture { None, Drag, Box, Click } gesture = Gesture::None;
    // The layer image it paints or shows as an overlay: PaintSession::LayerImage, or -1.
    int image = -1;
    QColor trail;            // the drag's trail under the brush ring
};
CanvasToolInfo canvas_tool_info(CanvasTool tool);

class HairCanvas : public QOpenGLWidget, protected QOpenGLFunctions_3_3_Core {
    Q_OBJECT
public:
    explicit HairCanvas(PaintSession* session, QWidget* parent = nullptr);
    ~HairCanvas() override;

    // Image pixel under a widget position, and back.
    QPointF toImage(QPointF widget) const;
    QPointF toWidget(QPointF image) const;
    void fitToWindow();
    void zoomBy(double factor, QPointF anchorWidget);
    void zoomCentred(double factor);  // about the view's centre
    void panBy(QPointF delta);        // widget pixels
    void actualPixels();              // one image pixel per screen pixel
    double scale() const { return scale_; }  // screen pixels per image pixel

    // Shows a finished render (linear RGBA, the photo's size) instead of the live preview; an
    // empty image goes back to the preview.
    void setRender(const Image& composite);
    bool showingRender() const { return !render_.isNull(); }

    // The canvas tool (CanvasTool). While a matte tool is chosen the layer's matte shows as an
    // overlay (red where fur may not grow); with a holdout tool the holdout (violet where the fur
    // is hidden); with a map tool, the map (green where it shortens or thins the fur).
    void setCanvasTool(CanvasTool tool) {
        tool_ = tool;
        overlayDirty_ = true;
        update();
    }
    bool showingOverlay() const { return !overlay_.isNull(); }
    CanvasTool canvasTool() const { return tool_; }

    // Eyedropper mode: a click picks the brush's colour from the photo instead of painting.
    void setEyedropper(bool on) { eyedropper_ = on; }
    bool eyedropper() const { return eyedropper_; }

    // Before/after: false shows the photo alone.
    void setShowFur(bool show);

    // Hairs now in the GPU buffers (committed and live), for tests and the status bar.
    std::size_t drawnHairs() const { return drawnHairs_ + drawnLive_; }
    // Draws one frame now into the widget's framebuffer and waits for the GL to finish it;
    // returns the milliseconds that took (for the preview benchmark).
    double drawFrameNow();
    // The committed fur is kept in tiles of the image at the view's scale (512 device pixels
    // square, each with its depth), drawn progressively: a frame draws the visible tiles that are
    // missing or out of date for at most a few milliseconds, shows what it has (the out-of-date
    // tile, or one of another scale, stretched) and asks for another frame. These mark every
    // tile out of date (as a change of lights or colours does).
    void invalidateFurCache();
    // Visible tiles not yet drawn, or out of date, after the last frame; and whether nothing is
    // left to do (no tile pending, every hair uploaded).
    int pendingTiles() const { return pendingTiles_; }
    // Whether the canvas shows the picture from before a change while the new one is made.
    bool holdingPicture() const { return holding_; }
    std::size_t heldFrames() const { return heldFrames_; }
    bool settled() const { return pendingTiles_ == 0 && !uploading_ && commit_.targets.empty() && !photoPending_; }
    // The frame once every visible tile is drawn (frames are drawn until then).
    QImage grabSettled();
    // Chunks of a whole groom's upload (131 072 hairs each) whose vertices and runs were built on
    // the canvas's worker, since it was made.
    std::size_t uploadedChunks() const { return workerChunks_; }
    // For tests: the upload's worker builds at most this many chunks of each upload and then waits
    // (0: no limit), so that a change of the groom can be made while an upload is under way.
    void holdUpload(std::size_t chunks);
    // Tiles drawn (from scratch, or a committed stroke drawn into them) since the canvas was made.
    int tileRenders() const { return tileRenders_; }
    int tileRedraws() const { return tileRedraws_; }  // of those, from scratch
    // Steps of tile drawing done between frames (the view at rest), since the canvas was made.
    int tileStepsBetweenFrames() const { return tileSteps_; }
    // Levels of detail: where a tile's hair is many layers deep, every k-th hair of a cell stands
    // in, widened so the fur keeps its opacity (on by default; off draws every hair).
    void setLevelOfDetail(bool on) {
        lod_ = on;
        invalidateFurCache();
    }
    // Bytes of the canvas's vertex and index buffers and tiles (GPU memory, or system memory
    // under a software rasterizer), for the status bar.
    std::size_t memoryBytes() const;
    // Hairs drawn into tiles in the last frame that drew any, and how many the groom had there.
    std::size_t lastTileHairs() const { return lastTileHairs_; }
    // Marks the view as moving (wheel, pan): tiles get a smaller share of each frame until it rests.
    void viewMoved();
    bool interacting() const { return interacting_; }
    // Frames that showed a tile of another scale (or nothing) where the view's own was not drawn yet.
    int reducedFrames() const { return reducedFrames_; }
    // Frames that redrew only the rectangle that changed (new hairs, the brush outline).
    int partialFrames() const { return partialFrames_; }
    // While a stroke of dense fur is drawn, every k-th of its new hairs stands in for the rest
    // (1: all are drawn); the committed stroke is drawn whole.
    int liveStride() const { return liveStride_; }
    // The next frame redraws everything (every tile from scratch).
    void redrawAll() {
        invalidateFurCache();
        fullNext_ = true;
        update();
    }

    QSize sizeHint() const override { return {800, 600}; }

signals:
    void frameDrawn();

protected:
    void initializeGL() override;
    void resizeGL(int w, int h) override;
    void paintGL() override;
    void mousePressEvent(QMouseEvent* e) override;
    void mouseMoveEvent(QMouseEvent* e) override;
    void mouseReleaseEvent(QMouseEvent* e) override;
    void tabletEvent(QTabletEvent* e) override;
    void wheelEvent(QWheelEvent* e) override;
    void keyPressEvent(QKeyEvent* e) override;
    void keyReleaseEvent(QKeyEvent* e) override;
    void leaveEvent(QEvent* e) override;

private:
    // One frame's plan, made by the sync steps and read by the passes (paintGL).
    struct Frame {
        bool full = false;        // redraw everything (else only `box`)
        QRectF changed;           // image pixels where hairs were added or the live layer cleared
        bool tiles = false;       // tiles were drawn (their areas are in `changed`)
        bool newTiles = false;    // ... some of them for the first time
        bool viewChanged = false; // the view moved, zoomed or resized since the last frame
        bool liveReset = false;   // the live layer is drawn again from its first hair
        QSize fbSize;             // the framebuffer, device pixels
        QRect box;                // widget pixels this frame redraws
        float sx = 0, sy = 0, ox = 0, oy = 0;  // image pixels to clip space
        CanvasToolInfo tool;
        bool ring = false;        // the brush outline is drawn
    };
    bool syncTextures();
    void syncHairs(Frame& f, QElapsedTimer& clock);
    void drawPhoto(const Frame& f);
    void drawFur(const Frame& f);
    void drawScreenFur(const Frame& f);  // a comb or erase stroke: the groom as it makes it
    void drawOverlay(const Frame& f);
    void drawDecorations(const Frame& f);
    // The picture under the decorations: the photo (or the render), the fur, the overlay, into
    // the framebuffer bound (target_).
    void drawPicture(const Frame& f);
    // Undo, redo and every edit that replaces fur already drawn (a holdout, a layer's look, the
    // depth): the picture as it was is kept on screen (held_) until the new one is whole (grown,
    // uploaded, every visible tile drawn), then shown in one frame, never a mixture of the two.
    // Painting, a view change or the render end the hold at once.
    bool replacingFur() const;
    bool newPictureWhole() const;
    // The committed hairs of one append (a stroke, or a piece of the groom's upload), bucketed
    // by the image cell of their roots (32 px): each cell a range of its chunk's indices, its
    // hairs in a fixed pseudo-random order so that any prefix is an even sample of them (the
    // levels of detail). Drawn run by run, cell by cell: a stroke drawn into a tile over the
    // runs before it gives exactly a redraw of that tile.
    static constexpr int kLods = 7;  // every 1st, 2nd, 4th ... 64th hair
    struct CellRange {
        int first = 0;               // its first index in the chunk's index buffer
        int count[kLods] = {};       // indices of the first ceil(n / 2^l) hairs
        int hairs = 0;
        float length = 0, width = 0;  // its hairs' mean length and root width, image px
        float area = 0;               // image px^2 its roots cover
        int cell = 0;
        QRectF bounds;               // image px its hairs reach
    };
    struct Run {
        std::size_t firstHair = 0, hairs = 0;
        std::size_t firstVertex = 0;  // in the chunk
        int firstIndex = 0, indices = 0;
        std::vector<CellRange> cells;
        QRectF bounds;
    };
    struct HairBuffer {
        QOpenGLVertexArrayObject vao;
        QOpenGLBuffer vbo{QOpenGLBuffer::VertexBuffer};
        QOpenGLBuffer ibo{QOpenGLBuffer::IndexBuffer};
        int indices = 0;
        std::size_t vertices = 0, vcap = 0, icap = 0;
        std::size_t hairs = 0, firstHair = 0;  // a committed chunk's hairs, from this one of the groom
        std::vector<Run> runs;                 // a committed chunk's runs, in order
        std::size_t indexedHairs = 0;          // its hairs already in runs
    };
    // One tile of the committed fur: image pixels [ix, ix + 1) x [iy, iy + 1) times kTile / scale,
    // premultiplied RGBA with its depth, at `scale` device pixels per image pixel.
    static constexpr int kTile = 512;
    struct FurTile {
        double scale = 0;
        int ix = 0, iy = 0;
        std::unique_ptr<QOpenGLFramebufferObject> fbo;
        bool drawn = false;   // it holds fur (maybe out of date)
        bool stale = true;    // it must be drawn again
        QRectF dirty;         // ... in this image area (null: all of it)
        std::uint64_t used = 0;
        QRectF image() const { return {ix * kTile / scale, iy * kTile / scale, kTile / scale, kTile / scale}; }
    };
    // Appends the hairs [drawnHairs_, to) to the chunks (a new chunk when the last is full);
    // `close` makes them (and any not yet indexed in the last chunk) a run. Returns the new run's
    // bounds (image px), empty when none was made.
    QRectF appendCommitted(const Groom& g, std::size_t to, bool close);
    void indexRun(HairBuffer& c, const Groom& g, std::size_t to);
    // The run of hairs [firstHair, to) (GL free, so the upload's worker makes them too): its
    // indices into `idx`, counted from the chunk's vertex firstVertex, sorted by cell and rank.
    // Stops early (the run unfinished) once `cancel` is set.
    static Run makeRun(const Groom& g, std::size_t firstHair, std::size_t to, std::size_t firstVertex, int firstIndex, int cols, int rows,
                       std::vector<GLuint>& idx, const std::atomic<bool>* cancel = nullptr);
    // The upload of a whole groom (opening, a depth change): a worker builds each chunk's
    // vertices and its run (UploadWork, a chunk or two ahead); the frames only copy finished
    // chunks into GL buffers, within their share of the frame. It reads the session's groom,
    // so the session's groomAboutToChange stops it (stopUploadWorker) before the groom changes.
    struct UploadWork;
    std::unique_ptr<UploadWork> upload_;
    QTimer uploadPoll_;             // while the frames wait for the worker: asks for one when a chunk is ready
    std::size_t workerChunks_ = 0;  // chunks the worker built and the frames uploaded
    std::size_t holdAfter_ = 0;     // holdUpload
    void uploadCommitted(const Groom& g);  // starts the progressive upload of every hair
    void startUploadWorker(const Groom& g);  // from drawnHairs_ to the groom's end
    void stopUploadWorker();        // cancels and joins it; what it built and was not uploaded goes
    bool continueUpload(const Groom& g, double budgetMs);  // true when it finished
    bool waitingForWorker() const;  // the upload is all that is left, and no chunk is ready
    QRectF truncateCommitted(const Groom& g);  // the image area the removed hairs covered
    HairBuffer& newChunk(std::size_t vcap, std::size_t icap);
    void destroyBuffer(HairBuffer& b);
    void drawLive(int fromIndex = 0);
    void bufferData(QOpenGLBuffer& buffer, GLenum target, std::size_t bytes, const void* data);
    void setHairUniforms(float sx, float sy, float ox, float oy);  // binds the hair program
    // Appends the hairs from `count` on (every stride-th); returns their bounds (image pixels).
    QRectF append(HairBuffer& b, const Groom& g, std::size_t& count, int stride = 1);
    int previewStride(const Groom& g) const;
    // Tiles.
    double tileScale() const;
    QRect visibleTiles(double s) const;  // tile indices (inclusive) the view shows at scale s
    QRectF tileOnScreen(const FurTile& t) const;  // device pixels, top-down
    FurTile& tileAt(double s, int ix, int iy);
    void markStale(const QRectF& image);  // every tile over that image area (null: all)
    void markStale(FurTile& t, const QRectF& image);
    // One draw call into a tile: a cell's hairs at its level of detail, in one of the two passes.
    struct TileDraw {
        HairBuffer* chunk;
        int first, count;
        float boost;
        int pass;
        std::size_t hairs;
    };
    void planRun(HairBuffer& c, const Run& r, const QRectF& image, double s, std::vector<TileDraw>& out) const;
    void beginTileDraws(const FurTile& t);
    std::size_t runTileDraws(const std::vector<TileDraw>& draws, std::size_t from, std::size_t to);  // hairs drawn
    void endTileDraws();
    void runBudgeted(const std::vector<TileDraw>& draws, std::size_t& next, const QElapsedTimer& clock, double budgetMs);
    void drawRunInto(FurTile& t, HairBuffer& c, const Run& r);
    // The tile being drawn, over as many frames as it takes, into a framebuffer of its own.
    struct TileJob {
        FurTile* tile = nullptr;
        std::unique_ptr<QOpenGLFramebufferObject> fbo;
        std::vector<TileDraw> draws;
        std::size_t next = 0;
        QRectF area;    // image px it draws (the tile, or the part a change touched)
        QRect scissor;  // that part in the tile's pixels (null: the whole tile)
    } job_;
    void dropTileJob();
    // Tile work between frames: while the view rests and tiles are being drawn, with nothing new
    // to show yet, the work goes on without a repaint (a frame also costs Qt's composition of
    // the window, 17 ms under llvmpipe); a frame is asked for once a tile is whole.
    QTimer tileWork_;
    QRectF workChanged_;      // image area of the tiles finished between frames, for the next one
    bool workNewTiles_ = false;
    int tileSteps_ = 0;
    void workTiles();
    void applyFit();  // the fitted view's scale and origin, while the view is fitted
    bool onlyTilesLeft() const;  // the tiles are all that is left, and the view rests
    std::unique_ptr<QOpenGLFramebufferObject> newTileFbo();
    void hairState();
    void blitLayer(GLuint texture, bool replace = false);  // replace: copied as it is, alpha too
    // A committed stroke being drawn over copies of the tiles it reaches.
    struct CommitTarget {
        FurTile* tile = nullptr;
        std::unique_ptr<QOpenGLFramebufferObject> fbo;
        std::vector<TileDraw> draws;
    };
    struct CommitJob {
        std::vector<CommitTarget> targets;
        std::size_t target = 0, next = 0;
        QRectF bounds;
        bool holdLive = false;  // the live layer still shows the stroke meanwhile
    } commit_;
    bool liveShown_ = false;    // the last frame showed the live layer
    bool advanceCommit(Frame& f, double budgetMs);
    void finishCommit(bool swap);
    int renderTiles(Frame& f, double budgetMs);  // returns visible tiles still pending
    void composeTiles(const Frame& f);
    void evictTiles();
    void uploadPhoto();
    void dropPhotoTexture(GLuint& texture);
    // Uploads up to `budget` bytes of the photo's levels (built on a worker above a few
    // megapixels); true when whole.
    bool continuePhotoUpload(std::size_t budget);
    void allocatePhotoTexture();  // immutable storage for photoPyramid_'s levels
    void setHairAttributes();
    void drawHairs(HairBuffer& b, int fromIndex = 0);  // in the two passes (see drawHairs)
    void drawTileQuad(GLuint texture, const QRectF& device, const QSize& fb);
    void cleanup();

    PaintSession* session_;
    std::unique_ptr<QOpenGLShaderProgram> photoProgram_, hairProgram_, blitProgram_;
    std::unique_ptr<QOpenGLFramebufferObject> fur_;      // a comb or erase stroke's groom as it makes it
    std::unique_ptr<QOpenGLFramebufferObject> liveFur_;  // the stroke being drawn (grow)
    QOpenGLVertexArrayObject blitVao_;
    QOpenGLBuffer blitVbo_{QOpenGLBuffer::VertexBuffer};
    std::vector<std::unique_ptr<FurTile>> tiles_;
    double fallbackScale_ = 0, lastTileScale_ = 0, lastFrameScale_ = 0;
    std::vector<std::unique_ptr<QOpenGLFramebufferObject>> spareFbos_;  // of evicted tiles, for new ones
    std::uint64_t frameNo_ = 0;
    int pendingTiles_ = 0, tileRenders_ = 0, tileRedraws_ = 0;
    std::size_t lastTileHairs_ = 0;
    double hairMs_ = 0.002;  // what a hair took to draw into a tile, lately (a moving average)
    bool lod_ = true, uploading_ = false;
    bool holdScreenFur_ = false;  // fur_ still shows a comb's result until the tiles have it
    std::unique_ptr<QOpenGLFramebufferObject> held_;  // the picture shown while holding_
    bool holding_ = false;
    std::size_t heldFrames_ = 0;  // frames that showed a held picture (tests)
    GLuint target_ = 0;           // where drawPicture draws: the widget's framebuffer, or held_
    double heldScale_ = 0;
    QPointF heldOrigin_;
    double lastViewScale_ = -1;
    QPointF lastViewOrigin_;
    QSize lastFb_;
    float zTop_ = 41.0f;     // above the highest surface point, for the hairs' depth test
    bool interacting_ = false;
    int reducedFrames_ = 0;
    QTimer settle_;
    QTimer liveWait_;        // a frame waiting for a growth about to finish
    QMetaObject::Connection contextGone_;
    int liveCached_ = 0;     // live indices already drawn into the cache
    std::unique_ptr<QOpenGLTexture> renderTexture_;
    GLuint photoTexture_ = 0;  // the photo and its mipmaps (immutable storage)
    // The photo's texture comes in over frames: its 8-bit levels (the photo and its mipmaps) are
    // built on a worker, then uploaded a few rows a frame into `photoNext_`, which replaces
    // `photoTexture_` when whole (a 24 MP photo was one 0.9 s frame).
    QFuture<std::vector<QImage>> photoLevels_;
    std::vector<QImage> photoPyramid_;
    GLuint photoNext_ = 0;
    int photoLevel_ = 0, photoRow_ = 0;
    bool photoPending_ = false;
    QImage render_;
    bool renderDirty_ = false;
    QOpenGLVertexArrayObject photoVao_;
    QOpenGLBuffer photoVbo_{QOpenGLBuffer::VertexBuffer};
    std::vector<std::unique_ptr<HairBuffer>> committed_;  // chunks, in the groom's order
    int gridCols_ = 1, gridRows_ = 1;  // the image's cells (kCell px)
    HairBuffer live_;
    bool photoDirty_ = true, groomDirty_ = true, liveDirty_ = true, glReady_ = false;
    std::size_t drawnHairs_ = 0, drawnLive_ = 0;
    std::uint64_t liveSerial_ = ~std::uint64_t(0);
    bool fullNext_ = true, lastShowFur_ = true;
    QRectF lastRing_;        // the brush outline the kept frame shows (widget pixels)
    int partialFrames_ = 0;
    int liveStride_ = 1;     // every k-th hair of the stroke being drawn is in the live buffers
    QRectF liveBounds_;      // image pixels the live layer's hairs cover
    std::uint64_t committedSerial_ = ~std::uint64_t(0);

    bool fit_ = true;
    double scale_ = 1.0;
    QPointF origin_;           // widget position of image pixel (0, 0)
    bool showFur_ = true;
    bool eyedropper_ = false;
    CanvasTool tool_ = CanvasTool::None;
    void applyTool();  // what a finished drag (mattePoints_) does with tool_
    bool overlayDirty_ = true;
    QImage overlay_;                                   // the overlay now shown (null: none)
    std::unique_ptr<QOpenGLTexture> overlayTexture_;
    // The layers' holdouts (GL_TEXTURE_2D_ARRAY of R8, one slice per layer that has one), for the
    // growth they were loaded from.
    GLuint holdoutTexture_ = 0;
    const void* holdoutGrowth_ = nullptr;
    std::vector<int> holdoutSlice_;  // per document layer: its slice, or -1
    void uploadHoldouts();
    // Per layer, the preview's colour gain (updateLayerGains), and the groom size it was found for.
    std::array<QVector3D, 16> layerGain_ = [] {
        std::array<QVector3D, 16> a;
        a.fill(QVector3D(1, 1, 1));
        return a;
    }();
    std::size_t gainHairs_ = 0;
    // The live stroke's size at which its layer's gain is next taken from it (syncHairs), and that
    // layer (-1: its gain was set before the stroke, by committed hairs).
    static constexpr std::size_t kFirstLiveGain = 300, kLastLiveGain = 20000;
    std::size_t liveGainAt_ = kFirstLiveGain;
    int liveGainLayer_ = -1;
    bool updateLayerGains(const Groom& committed, const Groom* live = nullptr);  // true: a gain changed
    void buildOverlay();
    std::vector<QPointF> mattePoints_;  // image pixels of the matte stroke being drawn
    bool painting_ = false, panning_ = false, resizing_ = false, spaceHeld_ = false, tabletDown_ = false;
    QPointF dragFrom_, cursor_{-1e9, -1e9};
    float resizeFrom_ = 0;
};

}  // namespace pelt::app
