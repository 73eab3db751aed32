#include "paint_session.hpp"

#include <QFile>
#include <QFileInfo>
#include <QLocale>
#include <QPointer>
#include <QThread>
#include <QUndoCommand>
#include <QtConcurrent/QtConcurrent>

#include <filesystem>
#include <functional>

#include "pelt/document_json.hpp"
#include "pelt/error.hpp"
#include "pelt/fidelity.hpp"
#include "pelt/image_edit.hpp"
#include "pelt/image_io.hpp"
#include "pelt/parameters.hpp"
#include "pelt/project.hpp"

namespace fs = std::filesystem;

namespace pelt::app {

namespace {

std::string native(const QString& path) { return QFile::encodeName(path).toStdString(); }

// The brush radius's range, photo pixels.
constexpr float kMinBrushRadius = 1.0f, kMaxBrushRadius = 2000.0f;

// The app's brush radius kept in a document (extra["app"]["brush_radius"], the documented place
// for application data); 0 when there is none, or it is no number in the brush's range (a file
// edited by hand is read, never refused, for what is only a convenience).
float stored_brush_radius(const Document& d) {
    const auto app = d.extra.find("app");
    if (app == d.extra.end() || !app->is_object()) return 0.0f;
    const auto r = app->find("brush_radius");
    if (r == app->end() || !r->is_number()) return 0.0f;
    const double v = r->get<double>();
    return std::isfinite(v) && v >= kMinBrushRadius && v <= kMaxBrushRadius ? float(v) : 0.0f;
}

std::vector<Point2> image_points(const std::vector<QPointF>& points) {
    std::vector<Point2> out;
    out.reserve(points.size());
    for (const QPointF& p : points) out.push_back({float(p.x()), float(p.y())});
    return out;
}

// Adds a committed stroke and its hairs; undo takes exactly those hairs away again.
class AddStrokeCommand : public QUndoCommand {
public:
    AddStrokeCommand(PaintSession* session, int layer, Stroke stroke, Groom hairs)
        : session_(session), layer_(layer), stroke_(std::move(stroke)), hairs_(std::move(hairs)) {
        setText(QObject::tr("Grow stroke (%n hairs)", nullptr, int(hairs_.size())));
    }
    void redo() override { session_->addStrokeHairs(layer_, stroke_, hairs_); }
    void undo() override { session_->removeLastStroke(layer_); }

private:
    PaintSession* session_;
    int layer_;
    Stroke stroke_;
    Groom hairs_;
};

void reserve_for_strokes(Groom& g) {
    // Strokes append to the groom on the UI thread: room for a quarter more (at least a million
    // hairs) taken here, on the worker, so that the first strokes after an open do not copy a
    // big groom (1.8 GB and 3.9 s at 20 M hairs).
    const std::size_t hairs = std::max<std::size_t>(1'000'000, g.size() / 4);
    const std::size_t per = g.size() ? g.points.size() / g.size() : 4;
    g.reserve_more(hairs, hairs * std::max<std::size_t>(per, 4));
}

}  // namespace

// The parts of a Growth that follow from its scene: lights, shading, surface, maps.
static void finish_growth(Growth& g) {
    g.lights = scene_lights(g.scene);
    g.shading = diffuse_shading(g.scene.depth.depth, photo_lights(g.lights));  // what the photo was lit by (pickColour)
    g.surface = std::make_unique<Surface>(g.scene.depth.depth);
    // The scene's maps point into its own images (it may be a copy): point them again.
    Scene& s = g.scene;
    for (std::size_t l = 0; l < s.maps.size(); ++l) {
        s.maps[l].matte = l < s.mattes.size() && !s.mattes[l].empty() ? &s.mattes[l] : nullptr;
        s.maps[l].length = l < s.length_maps.size() && !s.length_maps[l].empty() ? &s.length_maps[l] : nullptr;
        s.maps[l].density = l < s.density_maps.size() && !s.density_maps[l].empty() ? &s.density_maps[l] : nullptr;
    }
    g.maps = s.maps;
    attach_albedo(s, &g.lights, g.maps, g.albedo);
}

// An edit that sets one part of the document (depth settings, depth edits, lights, the layer
// list, the brush, a stroke): the part as it was and as it becomes, and how to set it, so undo
// is exact. With a merge id, an edit right after another of the same id, key and name (a slider
// dragged) merges into it: one step in the history.
template <class T>
class SetCommand : public QUndoCommand {
public:
    SetCommand(T before, T after, std::function<void(const T&)> apply, const QString& what, int mergeId = -1, qint64 key = 0)
        : before_(std::move(before)), after_(std::move(after)), apply_(std::move(apply)), id_(mergeId), key_(key) {
        setText(what);
    }
    int id() const override { return id_; }
    bool mergeWith(const QUndoCommand* other) override {
        const auto* o = static_cast<const SetCommand*>(other);  // the same id: the same T
        if (o->key_ != key_ || o->text() != text()) return false;
        after_ = o->after_;
        return true;
    }
    void redo() override { apply_(after_); }
    void undo() override { apply_(before_); }

private:
    T before_, after_;
    std::function<void(const T&)> apply_;
    int id_;
    qint64 key_;
};
// Merge ids, one per kind of SetCommand that merges.
enum : int { kMergeDepth = 1, kMergeBrush = 3, kMergeStroke = 4 };

// The layer list with the active layer.
struct LayerState {
    std::vector<Layer> layers;
    int active = 0;
};

// A comb or erase stroke: it changes hairs already there, so undo puts the groom back as it was.
class ReshapeStrokeCommand : public QUndoCommand {
public:
    ReshapeStrokeCommand(PaintSession* session, int layer, Stroke stroke, Groom before, Groom after)
        : session_(session), layer_(layer), stroke_(std::move(stroke)), before_(std::move(before)), after_(std::move(after)) {
        setText(stroke_.tool == Tool::Erase ? QObject::tr("Erase stroke") : QObject::tr("Comb stroke"));
    }
    void redo() override { session_->setStrokeGroom(layer_, &stroke_, after_); }
    void undo() override { session_->setStrokeGroom(layer_, nullptr, before_); }

private:
    PaintSession* session_;
    int layer_;
    Stroke stroke_;
    Groom before_, after_;
};

struct PaintSession::Loaded {
    Document doc;
    std::shared_ptr<const Growth> growth;
    Groom groom;
    QString path;
    bool project = false;
    bool cancelled = false;  // a rebuild made stale by a later edit
    bool keepGroom = false;  // a relight: the hairs as they are
    Image picture;           // a project's merged picture (the photo with the fur, as saved)
    QString error;
};

PaintSession::PaintSession(QObject* parent) : QObject(parent) {
    connect(&saveWatcher_, &QFutureWatcherBase::finished, this, [this] {
        // (waitForSave may have finished it already, and started a coalesced one since.)
        if (saving_ && saveWatcher_.isFinished()) finishSave();
    });
    connect(&openWatcher_, &QFutureWatcherBase::finished, this, [this] {
        const std::shared_ptr<Loaded> l = openWatcher_.result();
        loading_ = false;
        if (!l->error.isEmpty()) {
            emit openFailed(l->error);
            return;
        }
        if (saveJob_) saveJob_->detached = true;  // the old document's save still ends well
        pendingSave_.clear();
        undo_.clear();
        rebuildPending_ = false;
        recovered_ = false;
        doc_ = std::move(l->doc);
        growth_ = l->growth;
        picture_ = std::move(l->picture);
        emit groomAboutToChange();
        groom_ = std::move(l->groom);
        ++groomSerial_;
        live_.clear();
        projectPath_ = l->project ? l->path : QString();
        openedPath_ = l->path;
        // The layer painted on when it was saved; else the first visible strokes layer, else the
        // top visible one.
        layer_ = doc_.active_layer >= 0 && std::size_t(doc_.active_layer) < doc_.layers.size() ? doc_.active_layer : -1;
        for (std::size_t i = 0; i < doc_.layers.size() && layer_ < 0; ++i)
            if (doc_.layers[i].mode == LayerMode::Strokes && doc_.layers[i].visible) layer_ = int(i);
        for (std::size_t i = doc_.layers.size(); i-- > 0 && layer_ < 0;)
            if (doc_.layers[i].visible) layer_ = int(i);
        if (layer_ < 0) layer_ = 0;
        doc_.active_layer = layer_;
        brush_ = doc_.layers[std::size_t(layer_)].defaults;
        // The radius the document was saved with; else one for the photo's size (photo pixels).
        radius_ = stored_brush_radius(doc_);
        if (radius_ <= 0.0f) radius_ = new_brush_radius(growth_->scene.photo.width(), growth_->scene.photo.height());
        selected_ = selectedLayer_ = -1;
        emit opened();
        emit selectionChanged();
    });
    connect(&liveWatcher_, &QFutureWatcherBase::finished, this, &PaintSession::liveGrown);
    connect(&matteWatcher_, &QFutureWatcherBase::finished, this, [this] {
        const std::shared_ptr<Image> m = matteWatcher_.result();
        if (m && growth_ && m->same_size(growth_->scene.photo))
            setLayerImage(*m, smartTarget_ == LayerImage::Holdout ? tr("Smart holdout") : tr("Smart matte"), smartTarget_);
        emit smartMatteDone(m != nullptr);
    });
    connect(&rebuildWatcher_, &QFutureWatcherBase::finished, this, [this] {
        const std::shared_ptr<Loaded> l = rebuildWatcher_.result();
        if (!l->error.isEmpty()) {
            emit openFailed(l->error);
        } else if (!l->cancelled && l->doc == doc_ && l->keepGroom) {
            // New lights over the same hairs: the preview draws them again in the new light.
            growth_ = l->growth;
            rebuildPending_ = false;
            emit groomChanged();
            emit rebuilt();
        } else if (!l->cancelled && l->doc == doc_) {
            growth_ = l->growth;
            emit groomAboutToChange();
            groom_ = std::move(l->groom);
            ++groomSerial_;
            rebuildPending_ = false;
            emit groomChanged();
            emit rebuilt();
        }
        if (!l->error.isEmpty()) rebuildPending_ = false;
        // The document changed while this ran (another depth value, a stroke): once more.
        if ((l->cancelled || !(l->doc == doc_)) && growth_) startRebuild();
    });
}

PaintSession::~PaintSession() {
    // A save under way finishes: its file is published whole or not at all.
    saveWatcher_.waitForFinished();
    emit groomAboutToChange();
    matteWatcher_.waitForFinished();
    rebuildWatcher_.waitForFinished();
    openWatcher_.waitForFinished();
    liveWatcher_.waitForFinished();
}

void PaintSession::open(const QString& path) {
    if (loading_) openWatcher_.waitForFinished();
    loading_ = true;
    openWatcher_.setFuture(QtConcurrent::run([path]() {
        auto l = std::make_shared<Loaded>();
        l->path = path;
        const std::string p = native(path);
        try {
            Document doc;
            bool from_photo = false;
            const bool json = QFileInfo(path).suffix().compare("json", Qt::CaseInsensitive) == 0;
            if (is_project_path(p)) {
                doc = load_project(p);
                l->project = true;
                l->picture = read_project_picture(doc, p, "mergedimage.png");
            } else if (json) {
                doc = load_document(p);  // a JSON document: saved as a project from here on
            } else {
                std::error_code ec;
                const fs::path abs = fs::absolute(p, ec).lexically_normal();
                doc.base_dir = abs.parent_path();
                // A photo, or an OpenRaster image from another program: its merged image.
                ImageInfo info;
                doc.photo = new_document_photo(p, &info);
                // As pelt-cli new: hair length relative to the photo (then to its strands, below),
                // colour from what the fur covers, a calm relief (pelt/document.hpp).
                Layer fur = new_layer(info.width, info.height, LayerMode::Strokes);
                from_photo = true;
                fur.name = "Fur";
                doc.layers.push_back(fur);
                doc.depth = new_document_depth();
            }
            if (doc.layers.empty()) {
                // Nothing to paint on: a strokes layer. (A document with only fill layers is
                // painted on its last visible fill: strokes comb, erase and add to its fur. A new
                // layer without a matte would change the region its depth is estimated over.)
                Layer painted;
                painted.name = "Painted";
                painted.defaults.photo_colour = 1.0f;
                doc.layers.push_back(painted);
            }
            auto g = std::make_shared<Growth>();
            g->scene = load_scene(std::move(doc), p);
            if (from_photo) {
                // The hairs as long as the strands the photo shows, over all of it (no matte yet).
                Scene& s = g->scene;
                apply_strand_length(s.doc.layers.front(), estimate_strand_scale(s.photo).dash_px, s.photo.width(), s.photo.height());
            }
            finish_growth(*g);
            l->groom = groom_layers(g->scene.doc, *g->surface, g->maps);
            reserve_for_strokes(l->groom);
            l->doc = g->scene.doc;
            l->growth = std::move(g);
        } catch (const std::exception& e) {
            l->error = QString::fromStdString(e.what());
        }
        return l;
    }));
}

const Image& PaintSession::photo() const {
    static const Image none;
    return growth_ ? growth_->scene.photo : none;
}

const Image* PaintSession::layerImage(int layer, LayerImage which) const {
    if (!growth_ || layer < 0) return nullptr;
    const Scene& s = growth_->scene;
    const std::vector<Image>& v = which == LayerImage::Matte     ? s.mattes
                                  : which == LayerImage::Holdout ? s.holdouts
                                  : which == LayerImage::Length  ? s.length_maps
                                                                 : s.density_maps;
    return std::size_t(layer) < v.size() && !v[std::size_t(layer)].empty() ? &v[std::size_t(layer)] : nullptr;
}

const Image& PaintSession::depth() const {
    static const Image none;
    return growth_ ? growth_->scene.depth.depth : none;
}

const LightRig& PaintSession::lights() const {
    static const LightRig none;
    return growth_ ? growth_->lights : none;
}

void PaintSession::setSmoothing(float s) {
    const float v = std::isfinite(s) ? std::clamp(s, 0.0f, 1.0f) : smoothing_;
    if (v == smoothing_) return;
    smoothing_ = v;
    emit brushChanged();
}

void PaintSession::setBrushRadius(float r) {
    const float v = std::clamp(r, kMinBrushRadius, kMaxBrushRadius);
    if (v == radius_) return;
    radius_ = v;
    emit brushChanged();
}

Document PaintSession::documentToSave() const {
    Document d = doc_;
    if (!d.extra.contains("app") || !d.extra["app"].is_object()) d.extra["app"] = nlohmann::json::object();
    d.extra["app"]["brush_radius"] = radius_;
    return d;
}

void PaintSession::adoptRecovered(const QString& projectPath) {
    projectPath_ = projectPath;
    recovered_ = true;
}

bool PaintSession::busy() const {
    return stroking_ || finishing_ || liveWatcher_.isRunning() || rebuildWatcher_.isRunning() || rebuildPending_ || loading_ ||
           matteWatcher_.isRunning();
}

namespace {
// A stroke point as recorded: tilt clamped to what the document allows, or upright.
StrokePoint stroke_point(QPointF image, float pressure, QPointF tilt, bool useTilt) {
    const auto deg = [useTilt](double v) { return useTilt && std::isfinite(v) ? std::clamp(float(v), -90.0f, 90.0f) : 0.0f; };
    return {float(image.x()), float(image.y()), std::clamp(pressure, 0.0f, 1.0f), deg(tilt.x()), deg(tilt.y()), 0};
}
}  // namespace

void PaintSession::beginStroke(QPointF image, float pressure, std::optional<Tool> tool, QPointF tilt) {
    if (!growth_ || layer_ < 0) return;
    if (stroking_) endStroke();  // the previous stroke's release never came (a broken pointer grab)
    // A stroke still growing its last points is committed first when that is quick (a dab, a
    // short stroke: a few milliseconds); a big one is not waited for: the press is refused with a
    // notice, and the window stays responsive.
    if (finishing_) {
        const auto finishedSoon = [this] {
            QElapsedTimer waited;
            waited.start();
            while (liveWatcher_.isRunning() && waited.elapsed() < kWaitForFinishMs) QThread::msleep(1);
            return !liveWatcher_.isRunning();
        };
        while (finishing_) {  // afterGrowth may start one more growth (the final one)
            if (!finishedSoon()) {
                emit notice(tr("Still growing the last stroke (%1 %): paint again when it is in, or press Esc to cancel it")
                                .arg(int(std::lround(100.0 * growthProgress()))));
                return;
            }
            liveGrown();  // its finished() signal is then stale
        }
    }
    const Layer& layer = doc_.layers[std::size_t(layer_)];
    stroke_ = Stroke{};
    stroke_.tool = tool.value_or(tool_);
    if (stroke_.tool == Tool::Grow) stroke_.direction = direction_;
    stroke_.radius = radius_;
    stroke_.smoothing = smoothing_;
    stroke_.params = brush_;
    // The seed follows from the document: the same strokes painted again grow the same hairs.
    stroke_.seed = 1 + std::uint64_t(layer.strokes.size()) + 7919u * std::uint64_t(layer_);
    stroke_.points.push_back(stroke_point(image, pressure, tilt, useTilt_));
    warnIfOverBudget();
    stroking_ = true;
    grownPoints_ = 0;
    livePoints_ = 0;
    live_.clear();
    ++liveSerial_;
    startLiveGrowth();
}

void PaintSession::extendStroke(QPointF image, float pressure, QPointF tilt) {
    if (!stroking_) return;
    const StrokePoint& last = stroke_.points.back();
    const float dx = float(image.x()) - last.x, dy = float(image.y()) - last.y;
    if (dx * dx + dy * dy < 0.25f) return;  // under half a pixel: nothing new
    stroke_.points.push_back(stroke_point(image, pressure, tilt, useTilt_));
    if (liveWatcher_.isRunning()) return;  // liveGrown() grows these points next
    // A growth that finished but whose signal is still queued is taken first (starting another
    // would drop its hairs); taking it starts the growth of the new points.
    if (consumedGrowth_ != startedGrowth_) liveGrown();
    else startLiveGrowth();
}

void PaintSession::endStroke() {
    if (!stroking_) return;
    stroking_ = false;
    finishing_ = true;
    if (liveWatcher_.isRunning()) return;  // liveGrown() finishes it
    // A growth that finished but whose signal is still queued is taken now; else the last
    // growth's hairs (live_) are current.
    if (consumedGrowth_ != startedGrowth_) liveGrown();
    else afterGrowth();
}

void PaintSession::startLiveGrowth() {
    if (liveWatcher_.isRunning() || !growth_) return;
    const std::size_t n = stroke_.points.size();
    // While the brush moves, a grow stroke grows only its new part: the cells its new points
    // reach, but not those beyond its last point (its round end, left for the next piece, so every
    // cell is grown once with the nearest point and distance of the whole stroke: no seams
    // between the pieces, no burst of hairs where it starts), nor those the part grown before
    // grew. The cost per event follows the distance moved, not the stroke's length. While it is
    // drawn the path is taken as drawn (no smoothing, so pieces join exactly); at the release the
    // whole stroke is grown once more in one piece, smoothed: those are the hairs committed (and
    // the ones a reload grows).
    const bool incremental = stroke_.tool == Tool::Grow && !finishing_ && livePoints_ > 1 && n > livePoints_;
    const std::size_t k0 = incremental ? livePoints_ - 1 : 0;
    grownPoints_ = n;
    runningFull_ = !incremental;
    runningFinal_ = finishing_ || stroke_.tool != Tool::Grow;
    ++startedGrowth_;
    const std::shared_ptr<const Growth> g = growth_;
    Stroke s = stroke_;
    if (!runningFinal_) s.smoothing = 0.0f;
    if (incremental) s.points.assign(stroke_.points.begin() + std::ptrdiff_t(k0), stroke_.points.end());
    // The cells the stroke's earlier pieces grew (a fresh set when it is grown from its start).
    if (!incremental) liveCells_ = std::make_shared<std::vector<std::uint8_t>>();
    const std::shared_ptr<std::vector<std::uint8_t>> cells = runningFinal_ ? nullptr : liveCells_;
    const int li = layer_;
    const Layer layer = doc_.layers[std::size_t(li)];
    const std::uint32_t index = std::uint32_t(layer.strokes.size());
    // Grow: the stroke's hairs alone. Comb and erase: the whole groom with the stroke applied.
    const std::shared_ptr<const Groom> base = s.tool == Tool::Grow ? nullptr : std::make_shared<const Groom>(groom_);
    // The hair budget counts every hair the document holds (the committed ones and the pieces of
    // this stroke grown before) and the preview's buffers for them: a piece that would pass it is
    // refused before it allocates anything (pelt::GroomOptions), and says so.
    const std::size_t before = groom_.size() + (incremental ? live_.size() : 0);
    const double points = double(groom_.points.size()) + (incremental ? double(live_.points.size()) : 0.0);
    GroomOptions opt;
    opt.max_hairs = before < hairBudget_ ? hairBudget_ - before : 0;
    opt.reserved_bytes =
        groom_.bytes() + (incremental ? live_.bytes() : 0) + std::uint64_t(points / 3.0 * kPreviewBytesPerSegment) + kPreviewTileBytes;
    opt.later_bytes_per_segment = kPreviewBytesPerSegment;
    opt.defer_end_cap = cells != nullptr;
    liveControl_ = std::make_shared<TaskControl>();
    liveProgress_->store(0.0f);
    liveControl_->on_progress = [progress = liveProgress_](float f) { progress->store(f); };
    growthClock_.start();
    liveWatcher_.setFuture(QtConcurrent::run([g, s, li, layer, index, base, cells, opt, control = liveControl_,
                                              cache = orientation_]() mutable {
        auto out = std::make_shared<LiveGrowth>();
        if (base) out->hairs = *base;
        try {
            LayerMaps maps = std::size_t(li) < g->maps.size() ? g->maps[std::size_t(li)] : LayerMaps{};
            std::shared_ptr<const Image> field;
            if (s.tool == Tool::Grow && s.direction == StrokeDirection::Photo && !maps.orientation) {
                const std::lock_guard<std::mutex> lock(cache->m);
                if (cache->growth.lock() != g || cache->layer != li || !cache->field) {
                    cache->field = std::make_shared<const Image>(photo_orientation_map(g->scene.photo, maps.matte));
                    cache->growth = g;
                    cache->layer = li;
                }
                field = cache->field;
                maps.orientation = field.get();
            }
            opt.grown_cells = cells.get();
            opt.control = control.get();
            apply_stroke(out->hairs, s, index, layer, std::uint16_t(li), *g->surface, maps, opt);
        } catch (const CancelledError&) {
            out->hairs.clear();
            out->cancelled = true;
        } catch (const std::exception& e) {
            out->hairs.clear();  // over the hair or memory budget: nothing grows, and the artist is told why
            out->refused = QString::fromStdString(e.what());
        }
        return out;
    }));
}

void PaintSession::liveGrown() {
    // Each growth is taken once: a finished() signal after a synchronous wait is stale, and so is
    // the growth of a cancelled stroke; a stroke begun meanwhile then starts its own growth.
    if (liveWatcher_.isRunning()) return;
    if (consumedGrowth_ == startedGrowth_) {
        if (stroking_ || finishing_) afterGrowth();
        return;
    }
    consumedGrowth_ = startedGrowth_;
    livePoints_ = grownPoints_;
    lastGrowthFinal_ = runningFinal_;
    if (liveWatcher_.future().resultCount() > 0) {
        if (const std::shared_ptr<LiveGrowth> r = liveWatcher_.result(); r) {
            if (!r->refused.isEmpty()) {
                // Over the budget: the stroke is dropped whole (nothing of it is committed).
                abandonStroke();
                emit growthRefused(tr("This stroke was not grown: %1").arg(r->refused));
                return;
            }
            if (runningFull_) {
                live_ = std::move(r->hairs);
                ++liveSerial_;  // replaced: the canvas uploads it anew
            } else {
                live_.append(r->hairs);  // appended: the canvas uploads only the new hairs
            }
        }
    }
    // The growth of points that came in meanwhile starts first: the canvas, told of these hairs,
    // can then wait the few milliseconds for those too instead of drawing a frame behind.
    afterGrowth();
    emit liveHairsChanged();
}

void PaintSession::abandonStroke() {
    stroking_ = finishing_ = false;
    consumedGrowth_ = startedGrowth_;  // a growth still running is stale: its result is dropped
    live_.clear();
    ++liveSerial_;
    livePoints_ = grownPoints_ = 0;
    liveCells_.reset();
    emit liveHairsChanged();
}

bool PaintSession::cancelStroke() {
    if (!stroking_ && !finishing_) return false;
    if (liveControl_) liveControl_->cancel();
    abandonStroke();
    emit notice(tr("Stroke cancelled"));
    return true;
}

float PaintSession::growthProgress() const { return liveWatcher_.isRunning() ? liveProgress_->load() : 0.0f; }

double PaintSession::growthSeconds() const { return liveWatcher_.isRunning() ? double(growthClock_.elapsed()) / 1000.0 : 0.0; }

void PaintSession::warnIfOverBudget() {
    // A big brush: about how many hairs a stroke grows per 100 px, from the brush's disc where it
    // starts; when a stroke of a few brush widths would pass the hair budget, say so before it
    // grows (the piece that would pass it is refused).
    if (stroke_.tool != Tool::Grow || stroke_.radius < 40.0f || !growth_) return;
    const LayerMaps maps = std::size_t(layer_) < growth_->maps.size() ? growth_->maps[std::size_t(layer_)] : LayerMaps{};
    Stroke dab = stroke_;
    dab.smoothing = 0.0f;
    const double disc = estimate_stroke_hairs(dab, *growth_->surface, maps);
    const double per_px = disc / (3.14159265 * double(stroke_.radius) * double(stroke_.radius)) * 2.0 * double(stroke_.radius);
    const double room = double(hairBudget_) - double(groom_.size());
    if (per_px * 10.0 * double(stroke_.radius) > room)
        emit notice(tr("This brush grows about %1 hairs per 100 px of stroke; the document has room for %2 more: a long stroke "
                       "will be refused. A smaller radius or a lower density grows fewer.")
                        .arg(QLocale().toString(std::lround(per_px * 100.0)), QLocale().toString(std::llround(std::max(0.0, room)))));
}

void PaintSession::afterGrowth() {
    if (grownPoints_ != stroke_.points.size()) {
        startLiveGrowth();
        return;
    }
    if (!finishing_) return;
    if (!lastGrowthFinal_) {  // the committed hairs are those of the whole stroke grown at once
        startLiveGrowth();
        return;
    }
    finishing_ = false;
    Groom hairs = std::move(live_);
    live_.clear();
    ++liveSerial_;
    livePoints_ = 0;
    if (stroke_.tool == Tool::Grow) undo_.push(new AddStrokeCommand(this, layer_, stroke_, std::move(hairs)));
    else undo_.push(new ReshapeStrokeCommand(this, layer_, stroke_, groom_, std::move(hairs)));
    emit liveHairsChanged();
    emit strokeCommitted();
}

void PaintSession::addStrokeHairs(int layer, const Stroke& stroke, const Groom& hairs) {
    doc_.layers[std::size_t(layer)].strokes.push_back(stroke);
    emit groomAboutToChange();
    groom_.append(hairs);
    emit groomChanged();
}

void PaintSession::setStrokeGroom(int layer, const Stroke* stroke, const Groom& groom) {
    auto& strokes = doc_.layers[std::size_t(layer)].strokes;
    if (stroke) strokes.push_back(*stroke);
    else if (!strokes.empty()) strokes.pop_back();
    emit groomAboutToChange();
    groom_ = groom;
    ++groomSerial_;
    emit groomChanged();
}

void PaintSession::removeLastStroke(int layer) {
    auto& strokes = doc_.layers[std::size_t(layer)].strokes;
    if (strokes.empty()) return;
    const std::uint32_t index = std::uint32_t(strokes.size() - 1);
    strokes.pop_back();
    const auto gone = [&](std::size_t h) { return groom_.layer[h] == layer && groom_.source[h] == index; };
    // Usually the stroke's hairs are the last ones (it was the last added): what is left is then
    // a prefix of the groom, cut in place, which keeps the serial (the canvas only shortens its
    // buffers); else the groom is filtered (a copy).
    std::size_t tail = groom_.size();
    while (tail > 0 && gone(tail - 1)) --tail;
    bool prefix = true;
    for (std::size_t h = 0; h < tail && prefix; ++h) prefix = !gone(h);
    emit groomAboutToChange();
    if (prefix) {
        groom_.truncate(tail);
    } else {
        std::vector<std::uint8_t> keep(groom_.size());
        for (std::size_t h = 0; h < groom_.size(); ++h) keep[h] = !gone(h);
        groom_.filter(keep);
        ++groomSerial_;
    }
    emit groomChanged();
}

void PaintSession::setDepthSettings(const DepthSettings& settings) {
    if (!growth_ || settings == doc_.depth) return;
    undo_.push(new SetCommand<DepthSettings>(doc_.depth, settings, [this](const DepthSettings& d) { applyDepth(d); },
                                             tr("Depth settings"), kMergeDepth));
}

void PaintSession::applyDepth(const DepthSettings& settings) {
    doc_.depth = settings;
    emit depthChanged(settings);
    startRebuild();
}

void PaintSession::startRebuild(bool relight) {
    rebuildPending_ = true;  // until a result for the document as it is now is in
    if (!growth_) return;
    if (rebuildWatcher_.isRunning()) {
        // Stale now: it stops at its next check, and the finished handler starts this document's.
        if (rebuildControl_) rebuildControl_->cancel();
        return;
    }
    const std::shared_ptr<const Growth> old = growth_;
    const Document doc = doc_;
    rebuildControl_ = std::make_shared<TaskControl>();
    rebuildWatcher_.setFuture(QtConcurrent::run([old, doc, relight, control = rebuildControl_]() {
        auto l = std::make_shared<Loaded>();
        l->doc = doc;
        try {
            const Document& was = old->scene.doc;
            if (relight) {
                auto g = std::make_shared<Growth>();
                g->scene = old->scene;
                g->scene.doc = doc;
                finish_growth(*g);
                l->growth = std::move(g);
                l->keepGroom = true;
                return l;
            }
            if (!(was.depth == doc.depth) || was.depth_edits != doc.depth_edits || !(was.lights == doc.lights) ||
                (doc.lights.calibrate && uses_photo_colour(was) != uses_photo_colour(doc)) || was.layers.size() != doc.layers.size() ||
                !std::equal(was.layers.begin(), was.layers.end(), doc.layers.begin(), [](const Layer& a, const Layer& b) {
                    return a.matte == b.matte && a.holdout == b.holdout && a.modulation == b.modulation && a.visible == b.visible;
                })) {
                // The scene changed (depth, lights, a layer's images or the layer list): the
                // pipeline's one path, reusing what did not change (pelt::rebuild_scene).
                auto g = std::make_shared<Growth>();
                g->scene = rebuild_scene(old->scene, doc, {}, control.get());
                finish_growth(*g);
                l->growth = std::move(g);
            } else {
                l->growth = old;  // only strokes or hair parameters changed: the hairs are grown again
            }
            GroomOptions opt;
            opt.control = control.get();
            l->groom = groom_layers(doc, *l->growth->surface, l->growth->maps, opt);
            reserve_for_strokes(l->groom);
        } catch (const CancelledError&) {
            l->cancelled = true;
        } catch (const std::exception& e) {
            l->error = QString::fromStdString(e.what());
        }
        return l;
    }));
}

void PaintSession::editLayers(std::vector<Layer> layers, int active, const QString& what) {
    if (!growth_ || layers.empty()) return;
    undo_.push(new SetCommand<LayerState>({doc_.layers, layer_}, {std::move(layers), active},
                                          [this](const LayerState& l) { applyLayers(l.layers, l.active); }, what));
}

void PaintSession::applyLayers(const std::vector<Layer>& layers, int active) {
    // A rename (or its undo) changes no hair: nothing is grown again. The names are swapped in
    // to compare the rest, so no layer (with its strokes) is copied for it.
    bool names_only = layers.size() == doc_.layers.size();
    for (std::size_t i = 0; i < layers.size() && names_only; ++i) {
        std::string was = std::exchange(doc_.layers[i].name, layers[i].name);
        names_only = doc_.layers[i] == layers[i];
        doc_.layers[i].name = std::move(was);
    }
    doc_.layers = layers;
    layer_ = std::clamp(active, 0, int(layers.size()) - 1);
    doc_.active_layer = layers.empty() ? -1 : layer_;
    brush_ = doc_.layers[std::size_t(layer_)].defaults;
    emit layersChanged();
    emit brushChanged();
    // A rebuild under way is for the document before: it starts again once it sees the new one.
    if (!names_only || rebuildPending_) startRebuild();
}

void PaintSession::setLightSettings(const LightSettings& settings, const QString& what) {
    if (!growth_ || settings == doc_.lights) return;
    undo_.push(new SetCommand<LightSettings>(doc_.lights, settings, [this](const LightSettings& l) { applyLights(l); }, what));
}

void PaintSession::applyLights(const LightSettings& settings) {
    // The lights the photo was lit by as they were (the estimate's settings, the mode but for the
    // artist's lights on top): only added lights changed, which light the fur and change no
    // colour taken from the photo (pelt::photo_lights). With the hairs current, they stay.
    auto photo_part = [](LightSettings s) {
        if (s.mode == LightMode::Both) s.mode = LightMode::Auto;
        if (s.mode == LightMode::Auto) s.manual.clear();
        return s;
    };
    const bool relight = !rebuildPending_ && !rebuildWatcher_.isRunning() && doc_.lights.mode != LightMode::Manual &&
                         settings.mode != LightMode::Manual && photo_part(doc_.lights) == photo_part(settings);
    doc_.lights = settings;
    startRebuild(relight);  // the lights change the preview's shading (and else the colours taken from the photo)
}

bool PaintSession::pickColour(QPointF image) {
    if (!growth_) return false;
    const std::optional<Rgb> albedo = photo_albedo_at(growth_->scene.photo, growth_->shading, float(image.x()), float(image.y()));
    if (!albedo) return false;
    setBrush(with_picked_colour(brush_, *albedo), tr("Pick colour"));
    return true;
}

void PaintSession::paintMatte(const std::vector<QPointF>& points, float radius, bool erase, LayerImage target) {
    paintImage(points, radius, target, erase, 1.0f);
}

void PaintSession::paintMap(const std::vector<QPointF>& points, float radius, LayerImage target, float value) {
    paintImage(points, radius, target, false, value);
}

void PaintSession::paintImage(const std::vector<QPointF>& points, float radius, LayerImage target, bool erase, float value) {
    if (!growth_ || points.empty() || layer_ < 0) return;
    const Scene& sc = growth_->scene;
    const bool matte = target == LayerImage::Matte || target == LayerImage::Holdout;
    // A missing matte starts from nothing (the brush) or everything (the eraser); a missing
    // holdout from nothing; a missing modulation map from 1 (no change).
    const Image* have = layerImage(layer_, target);
    const float empty = target == LayerImage::Holdout ? 0.0f : matte && !erase ? 0.0f : 1.0f;
    Image m = have ? *have : Image(sc.photo.width(), sc.photo.height(), 1, empty);
    paint_plane(m, image_points(points), radius, !matte ? PlaneBrush::Toward : erase ? PlaneBrush::Erase : PlaneBrush::Paint, value);
    const QString what = target == LayerImage::Matte     ? (erase ? tr("Matte eraser") : tr("Matte brush"))
                         : target == LayerImage::Holdout ? (erase ? tr("Holdout eraser") : tr("Holdout brush"))
                         : target == LayerImage::Length  ? tr("Length map")
                                                         : tr("Density map");
    setLayerImage(m, what, target);
}

void PaintSession::setLayerImage(const Image& m, const QString& what, LayerImage target) {
    const std::size_t li = std::size_t(layer_);
    std::vector<Layer> layers = doc_.layers;
    std::string& field = target == LayerImage::Length    ? layers[li].modulation.length
                         : target == LayerImage::Density ? layers[li].modulation.density
                         : target == LayerImage::Holdout ? layers[li].holdout
                                                         : layers[li].matte;
    field = embed_plane(m, PlaneFormat::Png16);
    editLayers(std::move(layers), layer_, what);
}

void PaintSession::smartMatte(QRectF box, LayerImage target) {
    if (!growth_ || matteWatcher_.isRunning()) return;
    smartTarget_ = target;
    const std::shared_ptr<const Growth> g = growth_;
    matteWatcher_.setFuture(QtConcurrent::run([g, box]() -> std::shared_ptr<Image> {
        Image m = grabcut_matte(g->scene.photo, float(box.left()), float(box.top()), float(box.width()), float(box.height()));
        return m.empty() ? nullptr : std::make_shared<Image>(std::move(m));
    }));
}

void PaintSession::sculptDepth(const std::vector<QPointF>& points, float radius, Sculpt mode) {
    if (!growth_ || points.empty()) return;
    const Image& depth = growth_->scene.depth.depth;
    Image edits = doc_.depth_edits.empty() ? Image(depth.width(), depth.height(), 1, 0.0f)
                                          : read_document_channel(doc_, "document", "depth_edits", doc_.depth_edits, "Z");
    sculpt_depth(edits, depth, image_points(points), radius, mode);
    const QString what = mode == Sculpt::Pull ? tr("Pull depth") : mode == Sculpt::Push ? tr("Push depth") : tr("Smooth depth");
    undo_.push(new SetCommand<std::string>(doc_.depth_edits, embed_plane(edits, PlaneFormat::ExrZ),
                                           [this](const std::string& e) { applyDepthEdits(e); }, what));
}

void PaintSession::applyDepthEdits(const std::string& edits) {
    doc_.depth_edits = edits;
    startRebuild();
}

void PaintSession::setRenderSamples(int samples) {
    const Param<RenderSettings>& spp = *find_render_parameter("samples_per_pixel");
    if (samples >= spp.min && samples <= spp.max) doc_.render.samples_per_pixel = samples;
}

void PaintSession::setRenderMatchPlate(bool on) { doc_.render.match_plate = on; }

void PaintSession::setRenderNoiseThreshold(double share) {
    const Param<RenderSettings>& noise = *find_render_parameter("noise_threshold");
    if (share >= noise.min && share <= noise.max) doc_.render.noise_threshold = float(share);
}

void PaintSession::setActiveLayer(int layer) {
    if (layer < 0 || layer >= int(doc_.layers.size()) || layer == layer_) return;
    layer_ = layer;
    doc_.active_layer = layer;  // saved with the document, not a step in the history
    brush_ = doc_.layers[std::size_t(layer_)].defaults;
    emit layersChanged();
    emit brushChanged();
    emit selectionChanged();  // a selection belongs to its layer
}

void PaintSession::setBrush(const HairParams& params, const QString& what) {
    if (!growth_ || layer_ < 0) {
        brush_ = params;
        emit brushChanged();
        return;
    }
    const HairParams& defaults = doc_.layers[std::size_t(layer_)].defaults;
    if (params == defaults) {
        brush_ = params;
        emit brushChanged();
        return;
    }
    const int layer = layer_;
    undo_.push(new SetCommand<HairParams>(defaults, params, [this, layer](const HairParams& p) { applyBrush(layer, p); }, what,
                                          kMergeBrush, layer));
}

void PaintSession::applyBrush(int layer, const HairParams& params) {
    if (layer < 0 || layer >= int(doc_.layers.size())) return;
    Layer& l = doc_.layers[std::size_t(layer)];
    l.defaults = params;
    if (layer == layer_) brush_ = params;
    emit brushChanged();
    if (l.mode == LayerMode::Fill && l.visible) startRebuild();  // a fill grows with its defaults
}

int PaintSession::selectStrokeAt(QPointF image) {
    int best = -1;
    float bestRatio = 1.0f;
    if (growth_ && layer_ >= 0) {
        const auto& strokes = doc_.layers[std::size_t(layer_)].strokes;
        const float px = float(image.x()), py = float(image.y());
        for (std::size_t i = 0; i < strokes.size(); ++i) {
            const Stroke& st = strokes[i];
            if (st.tool != Tool::Grow || st.points.empty() || !(st.radius > 0)) continue;
            const float ratio = distance_to_polyline(st.points, px, py) / st.radius;
            if (ratio <= bestRatio) {  // <=: the later of two as near, which is drawn over it
                bestRatio = ratio;
                best = int(i);
            }
        }
    }
    selectStroke(best);
    return best;
}

void PaintSession::selectStroke(int index) {
    const int n = growth_ && layer_ >= 0 ? int(doc_.layers[std::size_t(layer_)].strokes.size()) : 0;
    const int sel = index >= 0 && index < n ? index : -1;
    if (sel == selectedStroke() && (sel < 0 || selectedLayer_ == layer_)) return;
    selected_ = sel;
    selectedLayer_ = sel >= 0 ? layer_ : -1;
    emit selectionChanged();
}

int PaintSession::selectedStroke() const {
    if (selected_ < 0 || selectedLayer_ != layer_ || layer_ < 0 || layer_ >= int(doc_.layers.size())) return -1;
    return selected_ < int(doc_.layers[std::size_t(layer_)].strokes.size()) ? selected_ : -1;
}

const Stroke* PaintSession::selectedStrokeData() const {
    const int i = selectedStroke();
    return i < 0 ? nullptr : &doc_.layers[std::size_t(layer_)].strokes[std::size_t(i)];
}

void PaintSession::editSelectedStroke(const HairParams& params, float radius, float smoothing, const QString& what) {
    const Stroke* st = selectedStrokeData();
    if (!st || !(radius > 0) || !std::isfinite(radius) || !(smoothing >= 0.0f && smoothing <= 1.0f)) return;
    Stroke after = *st;
    after.params = params;
    after.radius = radius;
    after.smoothing = smoothing;
    if (after == *st) return;
    const int layer = layer_, index = selectedStroke();
    undo_.push(new SetCommand<Stroke>(*st, std::move(after), [this, layer, index](const Stroke& v) { applyStroke(layer, index, v); },
                                      what, kMergeStroke, (qint64(layer) << 32) | qint64(index)));
}

void PaintSession::applyStroke(int layer, int index, const Stroke& stroke) {
    if (layer < 0 || layer >= int(doc_.layers.size())) return;
    auto& strokes = doc_.layers[std::size_t(layer)].strokes;
    if (index < 0 || index >= int(strokes.size())) return;
    strokes[std::size_t(index)] = stroke;
    if (layer == layer_) {
        selected_ = index;
        selectedLayer_ = layer;
    }
    emit selectionChanged();
    startRebuild();  // the depth and lights stay: only the hairs are grown again
}

void PaintSession::deleteSelectedStroke() {
    const int i = selectedStroke();
    if (i < 0) return;
    std::vector<Layer> layers = doc_.layers;
    auto& strokes = layers[std::size_t(layer_)].strokes;
    strokes.erase(strokes.begin() + i);
    selectStroke(-1);
    editLayers(std::move(layers), layer_, tr("Delete stroke"));
}

void PaintSession::startSave(const QString& path) {
    if (!growth_) throw UsageError("nothing to save: no photo is open");
    if (saving_) {
        pendingSave_ = path;  // after the running one, with the document as it is then
        return;
    }
    // The snapshot: the document copied, the scene (photo, depth, mattes) and the lights shared
    // (a growth is never changed, only replaced). Its hairs are grown again from it on the worker
    // (the same hairs the groom holds and a reopen grows): a copy of millions of hairs here would
    // hold the window (150 ms at 2 M). While a rebuild is still coming in, the growth is of the
    // document before it: the groom that goes with it is copied instead.
    auto job = std::make_shared<SaveJob>();
    job->path = path;
    job->undoIndex = undo_.index();
    saveJob_ = job;
    saving_ = true;
    emit saveProgress(0.0f);
    const bool regrow = !rebuildPending_ && !rebuildWatcher_.isRunning();
    Groom held;
    if (!regrow) held = groom_;
    // A core is left to the window (and the artist's strokes): the save is background work.
    const int threads = std::max(1, QThread::idealThreadCount() - 1);
    saveWatcher_.setFuture(QtConcurrent::run([job, doc = documentToSave(), growth = growth_, groom = std::move(held), regrow, threads,
                                              self = QPointer<PaintSession>(this)]() mutable {
        try {
          with_threads(threads, [&] {
            TaskControl control;
            control.on_progress = [job, self](float f) {
                // At most a hundred reports: the status bar's percent.
                const float old = job->progress.exchange(f);
                if (int(old * 100.0f) != int(f * 100.0f) && self)
                    QMetaObject::invokeMethod(self, [self, f] { if (self) emit self->saveProgress(f); }, Qt::QueuedConnection);
            };
            const float grown = regrow ? 0.1f : 0.0f;  // the growth's share of the progress
            if (regrow) {
                TaskControl growing(control, 0.0f, grown);
                GroomOptions opt;
                opt.control = &growing;
                groom = groom_layers(doc, *growth->surface, growth->maps, opt);
            }
            // The project's pictures are the renderer's (as pelt-cli pack makes them), so other
            // programs show the fur as it renders.
            TaskControl drawing(control, grown, 1.0f);
            const ProjectPictures pictures = project_pictures(growth->scene, std::move(groom), growth->lights, 4, &drawing, &doc);
            ProjectSaveOptions o;
            o.layer_pictures = &pictures.layers;
            o.merged = &pictures.merged;
            o.photo = &growth->scene.photo;
            save_project(doc, native(job->path), o);
          });
        } catch (const std::exception& e) {
            job->failure = std::current_exception();
            job->error = QString::fromStdString(e.what());
            if (job->error.isEmpty()) job->error = QStringLiteral("the project could not be written");
        }
    }));
}

void PaintSession::finishSave() {
    const std::shared_ptr<SaveJob> job = saveJob_;
    saving_ = false;
    if (!job) return;
    saveJob_.reset();
    lastSaveFailure_ = job->failure;
    if (job->detached) {
        if (!job->error.isEmpty()) emit saveFailed(job->path, job->error);
        else emit notice(tr("Saved %1").arg(QFileInfo(job->path).fileName()));
        return;
    }
    if (job->error.isEmpty()) {
        projectPath_ = job->path;
        recovered_ = false;
        // Clean only if the document is still the one saved; else the file holds an older state.
        if (undo_.index() == job->undoIndex) undo_.setClean();
        emit saved(job->path);
    } else {
        emit saveFailed(job->path, job->error);
    }
    if (!pendingSave_.isEmpty()) {
        const QString next = std::exchange(pendingSave_, QString());
        if (job->error.isEmpty() && next == job->path && undo_.isClean()) return;  // nothing new to save
        startSave(next);
    }
}

void PaintSession::waitForSave() {
    while (saving_) {
        saveWatcher_.waitForFinished();
        finishSave();  // may start the coalesced one
    }
}

void PaintSession::saveAs(const QString& path) {
    waitForSave();
    startSave(path);
    waitForSave();
    if (lastSaveFailure_) std::rethrow_exception(std::exchange(lastSaveFailure_, nullptr));
}

}  // namespace pelt::app
