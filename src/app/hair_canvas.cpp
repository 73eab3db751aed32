#include "hair_canvas.hpp"

#include <QElapsedTimer>
#include <QKeyEvent>
#include <QMouseEvent>
#include <QOpenGLContext>
#include <QOpenGLExtraFunctions>
#include <QOpenGLFramebufferObject>
#include <QPainter>
#include <QPainterPath>
#include <QSurfaceFormat>
#include <QTabletEvent>
#include <QWheelEvent>
#include <QtConcurrent/QtConcurrentRun>

#include <algorithm>
#include <array>
#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <cmath>
#include <cstring>
#include <deque>
#include <limits>
#include <mutex>
#include <thread>
#include <utility>
#include <vector>

#include "paint_session.hpp"
#include "qt_image.hpp"
#include "pelt/pipeline.hpp"
#include "pelt/shading.hpp"

namespace pelt::app {

namespace {

// The photo as a textured rectangle in image pixels.
const char* kPhotoVertex = R"(#version 330 core
layout(location = 0) in vec2 pos;
uniform vec2 scale;
uniform vec2 offset;
uniform vec2 size;
out vec2 uv;
void main() {
    uv = pos / size;
    gl_Position = vec4(pos * scale + offset, 0.999, 1.0);
}
)";

const char* kPhotoFragment = R"(#version 330 core
in vec2 uv;
uniform sampler2D photo;
out vec4 colour;
void main() { colour = texture(photo, uv); }
)";

// Hairs as ribbons facing the camera: each control sample is two vertices, pushed apart across
// the hair's screen direction by its half width. Under half a screen pixel the ribbon is widened
// to one pixel and made transparent in proportion, so thin hair neither aliases nor vanishes.
// Lit per vertex (a hair's tangent turns slowly along it): the fragments, many times the
// vertices for dense fur, then only write the colour, which is what makes a brush of dense hair
// fast under a software rasterizer.
// The lighting is the renderer's Kajiya-Kay (Kajiya and Kay 1989;
// pelt/shading.hpp: kd sin(T, L), the
// highlight ks max(0, -cos(a + b))^p in the layer's highlight colour, the hair-coloured second
// highlight shifted 0.1 rad with exponent 15, Banks' soft self-shadowing, / pi) with each layer's
// shading parameters, and its colours decode and encode with the exact sRGB curve (IEC 61966-2-1,
// as pelt::srgb_to_linear and linear_to_srgb do). The ambient is scaled as the renderer's dual
// scattering sees it on average (ambientScale). The colour's fourth byte is the hair's layer.
const char* kHairVertex = R"(#version 330 core
layout(location = 0) in vec3 pos;
layout(location = 1) in vec3 tangent;
layout(location = 2) in float side;    // signed half width, image pixels
layout(location = 3) in vec4 colour;   // sRGB-encoded; alpha: the document layer / 255
layout(location = 4) in vec3 normal;   // the surface normal at the root
uniform vec2 scale;
uniform vec2 offset;
uniform float pxPerImage;
uniform float zTop;
uniform float widthBoost;   // > 1 while a reduced set stands in for every hair
uniform int nLights;
uniform vec3 lightDir[8];
uniform vec3 lightColour[8];
uniform vec3 ambient;
uniform float ambientScale;
uniform vec4 layerKK[16];    // per layer: kd, ks, p, secondary
uniform vec3 layerSpec[16];  // per layer: the highlight's colour
uniform int layerHoldout[16];  // per layer: its slice of the holdout textures, or -1
uniform vec3 layerGain[16];  // per layer: the preview's stand-in for the colour calibration
out vec4 vColour;           // premultiplied, sRGB-encoded
out vec2 vImage;            // image pixels
flat out int vHoldout;
// The sRGB transfer functions of pelt/image.hpp (IEC 61966-2-1), in GLSL.
vec3 toLinear(vec3 s) { return mix(s / 12.92, pow((s + 0.055) / 1.055, vec3(2.4)), step(vec3(0.04045), s)); }
vec3 toSrgb(vec3 c) { return mix(12.92 * c, 1.055 * pow(c, vec3(1.0 / 2.4)) - 0.055, step(vec3(0.0031308), c)); }
void main() {
    vec2 t2 = tangent.xy;
    float l = length(t2);
    vec2 n = l > 1e-6 ? vec2(-t2.y, t2.x) / l : vec2(1.0, 0.0);
    float w = abs(side) * widthBoost;
    float wUse = max(w, 0.5 / pxPerImage);
    // Under half a screen pixel the ribbon is widened to one pixel and made transparent in proportion.
    float alpha = clamp(w / wUse, 0.0, 1.0);
    vec2 p = pos.xy + n * sign(side) * wUse;
    float z = clamp((pos.z + 1.0) / (zTop + 2.0), 0.0, 1.0);  // toward the viewer: nearer
    gl_Position = vec4(p * scale + offset, 0.99 - 1.98 * z, 1.0);
    vImage = p;
    int layer = min(int(colour.a * 255.0 + 0.5), 15);
    vHoldout = layerHoldout[layer];
    vec4 kk = layerKK[layer];

    vec3 albedo = toLinear(colour.rgb);
    vec3 T = normalize(tangent);
    vec3 N = normalize(normal);
    float tv = T.z;
    float sv = sqrt(max(0.0, 1.0 - tv * tv));
    vec3 c = albedo * ambient * ambientScale;
    const float shift = 0.2;  // twice the second highlight's shift
    for (int i = 0; i < nLights; ++i) {
        float tl = dot(T, lightDir[i]);
        float sl = sqrt(max(0.0, 1.0 - tl * tl));
        float cosab = tl * tv - sl * sv, sinab = sl * tv + tl * sv;
        float spec = kk.y * pow(clamp(-cosab, 0.0, 1.0), kk.z);
        float spec2 = kk.w * pow(clamp(-cosab * cos(shift) + sinab * sin(shift), 0.0, 1.0), 15.0);
        float x = dot(N, lightDir[i]);
        float banks = x >= 0.1 ? x : (x <= -0.1 ? 0.0 : (x + 0.1) * (x + 0.1) / 0.4);
        c += lightColour[i] * (albedo * (kk.x * sl + spec2) + layerSpec[layer] * spec) * (banks * 0.318309886);
    }
    vColour = vec4(toSrgb(clamp(c * layerGain[layer], 0.0, 1.0)) * alpha, alpha);
}
)";

// A layer's holdout hides its fur: per pixel of the image, as the renderer does.
const char* kHairFragment = R"(#version 330 core
in vec4 vColour;
in vec2 vImage;
flat in int vHoldout;
uniform sampler2DArray holdouts;
uniform vec2 imageSize;
uniform int alphaPass;  // 0: the fragments at least half opaque, 1: the others, 2: all
out vec4 fragColour;
void main() {
    // The render's frame is the photo: no fur past its edge.
    if (vImage.x < 0.0 || vImage.y < 0.0 || vImage.x >= imageSize.x || vImage.y >= imageSize.y) discard;
    float h = 0.0;
    if (vHoldout >= 0) h = texelFetch(holdouts, ivec3(ivec2(floor(vImage)), vHoldout), 0).r;
    if (h >= 0.999) discard;  // nor does it hide what lies behind it
    vec4 c = vColour * (1.0 - h);
    if ((alphaPass == 0 && c.a < 0.5) || (alphaPass == 1 && c.a >= 0.5)) discard;
    fragColour = c;
}
)";

// The cached fur layer (premultiplied RGBA in a framebuffer of the widget's size) over the photo.
const char* kBlitVertex = R"(#version 330 core
layout(location = 0) in vec2 pos;
uniform vec4 rect;  // where the texture goes, clip space: left, bottom, right, top
out vec2 uv;
void main() {
    uv = pos * 0.5 + 0.5;
    gl_Position = vec4(mix(rect.xy, rect.zw, uv), 0.0, 1.0);
}
)";

const char* kBlitFragment = R"(#version 330 core
in vec2 uv;
uniform sampler2D fur;
out vec4 colour;
void main() { colour = texture(fur, uv); }
)";

// 28 bytes: the position and half width as floats, the tangent and the root's normal as signed
// 10-bit normalized components (GL_INT_2_10_10_10_REV; a 1/511 step is far below what the
// lighting shows), the colour as sRGB bytes. 1 M hairs of two segments take 392 MB, not 616.
struct HairVertex {
    float p[3];
    std::uint32_t t;
    std::uint32_t n;
    unsigned char colour[4];
    float side;
};
static_assert(sizeof(HairVertex) == 28);

// A unit vector as GL_INT_2_10_10_10_REV: x in bits 0-9, y in 10-19, z in 20-29, w = 0.
std::uint32_t pack_snorm10(float x, float y, float z) {
    auto q = [](float v) {
        const int i = int(std::lround(std::clamp(std::isfinite(v) ? v : 0.0f, -1.0f, 1.0f) * 511.0f));
        return std::uint32_t(i) & 0x3ffu;
    };
    return q(x) | (q(y) << 10) | (q(z) << 20);
}


constexpr GLuint kRestart = 0xffffffffu;
constexpr int kShadedLayers = 16;  // layers with their own shading uniforms
// The share of the ambient light the preview's fur gets under dual scattering: the renderer
// scales it by kAmbientSky (0.5, the body's half of the sky) times the openness its shadow rays
// find, which the preview cannot trace; this is that product's mean on the examples.
constexpr float kPreviewDualAmbient = 0.35f;

}  // namespace

// Every stride-th hair (by index) from `from` on.
void build_hairs(const Groom& g, std::size_t from, std::size_t to, GLuint base, std::vector<HairVertex>& verts, std::vector<GLuint>* idx, int stride = 1);

struct HairCanvas::UploadWork {
    // A chunk as the worker builds it: hairs [from, to), their vertices, and their run (indices
    // counted from the chunk's first vertex).
    struct Chunk {
        std::size_t from = 0, to = 0;
        std::vector<HairVertex> verts;
        std::vector<GLuint> idx;
        Run run;
    };
    std::mutex m;
    std::condition_variable cv;
    std::deque<Chunk> ready;  // built, not yet uploaded (at most kAhead)
    bool failed = false;      // out of memory on the worker: the frames build the rest
    std::size_t built = 0, holdAfter = 0;  // HairCanvas::holdUpload
    std::atomic<bool> cancelled{false};
    std::thread thread;
    static constexpr std::size_t kAhead = 2;

    // Builds the chunks of hairs [from, end) in order (kUploadChunk hairs each, as the frames
    // make them into GL chunks), at most kAhead ahead of the uploads; reads the groom only here.
    void run(const Groom& g, std::size_t from, std::size_t end, int cols, int rows);
    // One chunk, hairs [from, min(end, from + kUploadChunk)); unfinished once `cancel` is set.
    static Chunk build(const Groom& g, std::size_t from, std::size_t end, int cols, int rows, const std::atomic<bool>* cancel);
    bool nothingToTake() {  // no chunk ready, and the worker still at work
        std::lock_guard lock(m);
        return ready.empty() && !failed;
    }
    void stop() {
        {
            std::lock_guard lock(m);  // so that the worker cannot miss it between its check and its wait
            cancelled = true;
        }
        cv.notify_all();
        if (thread.joinable()) thread.join();
    }
};

HairCanvas::HairCanvas(PaintSession* session, QWidget* parent) : QOpenGLWidget(parent), session_(session) {
    QSurfaceFormat f = format();
    f.setVersion(3, 3);
    f.setProfile(QSurfaceFormat::CoreProfile);
    f.setDepthBufferSize(24);
    setFormat(f);
    // The framebuffer keeps its contents between frames: while a stroke grows or the cursor moves,
    // a frame redraws only the rectangle that changed (see paintGL).
    setUpdateBehavior(QOpenGLWidget::PartialUpdate);
    setFocusPolicy(Qt::StrongFocus);
    setMouseTracking(true);
    setAttribute(Qt::WA_TabletTracking);
    settle_.setSingleShot(true);
    settle_.setInterval(180);
    connect(&settle_, &QTimer::timeout, this, [this] {
        interacting_ = false;
        update();
    });
    connect(session_, &PaintSession::opened, this, [this] {
        photoDirty_ = groomDirty_ = liveDirty_ = true;
        fit_ = true;
        update();
    });
    connect(session_, &PaintSession::groomChanged, this, [this] {
        groomDirty_ = true;
        overlayDirty_ = true;
        update();
    });
    connect(session_, &PaintSession::selectionChanged, this, &HairCanvas::redrawAll);
    // [ and ] resize the brush: its outline follows at once, not when the pointer next moves.
    connect(session_, &PaintSession::brushChanged, this, qOverload<>(&QWidget::update));
    connect(session_, &PaintSession::layersChanged, this, [this] {
        overlayDirty_ = true;
        update();
    });
    connect(session_, &PaintSession::liveHairsChanged, this, [this] {
        liveDirty_ = true;
        // A growth of the points that came in meanwhile is already running and takes a few
        // milliseconds: the frame waits for it (at most 12 ms) so that it shows the newest points
        // instead of one frame later (a frame costs far more than that growth under llvmpipe).
        if (session_->growing() && !liveWait_.isActive()) liveWait_.start();
        else if (!session_->growing()) {
            liveWait_.stop();
            update();
        }
    });
    // The upload's worker reads the groom: it stops before the groom changes.
    connect(session_, &PaintSession::groomAboutToChange, this, &HairCanvas::stopUploadWorker);
    uploadPoll_.setInterval(3);
    connect(&uploadPoll_, &QTimer::timeout, this, [this] {
        if (upload_ && upload_->nothingToTake()) return;
        uploadPoll_.stop();
        update();
    });
    tileWork_.setSingleShot(true);
    tileWork_.setInterval(0);
    connect(&tileWork_, &QTimer::timeout, this, &HairCanvas::workTiles);
    liveWait_.setSingleShot(true);
    liveWait_.setInterval(12);
    connect(&liveWait_, &QTimer::timeout, this, qOverload<>(&QWidget::update));
}

HairCanvas::~HairCanvas() {
    stopUploadWorker();
    // The context outlives this destructor (QOpenGLWidget's own destroys it): its
    // aboutToBeDestroyed must not call back into a HairCanvas that is gone.
    QObject::disconnect(contextGone_);
    makeCurrent();
    cleanup();
    doneCurrent();
}

void HairCanvas::cleanup() {
    if (!glReady_) return;
    dropPhotoTexture(photoTexture_);
    dropPhotoTexture(photoNext_);
    photoPyramid_.clear();
    photoLevels_ = {};
    photoPending_ = false;
    photoDirty_ = true;
    renderTexture_.reset();
    overlayTexture_.reset();
    if (holdoutTexture_) glDeleteTextures(1, &holdoutTexture_);
    holdoutTexture_ = 0;
    holdoutGrowth_ = nullptr;
    overlayDirty_ = true;
    renderDirty_ = !render_.isNull();
    photoProgram_.reset();
    hairProgram_.reset();
    stopUploadWorker();
    for (auto& c : committed_) destroyBuffer(*c);
    committed_.clear();
    drawnHairs_ = 0;
    uploading_ = false;
    dropTileJob();
    for (CommitTarget& ct : commit_.targets) ct.fbo.reset();
    commit_.targets.clear();
    commit_.holdLive = false;
    job_.fbo.reset();
    spareFbos_.clear();
    tiles_.clear();
    pendingTiles_ = 0;
    destroyBuffer(live_);
    photoVao_.destroy();
    photoVbo_.destroy();
    blitVao_.destroy();
    blitVbo_.destroy();
    blitProgram_.reset();
    fur_.reset();
    liveFur_.reset();
    holdScreenFur_ = false;
    glReady_ = false;
}

void HairCanvas::initializeGL() {
    initializeOpenGLFunctions();
    QObject::disconnect(contextGone_);
    contextGone_ = connect(context(), &QOpenGLContext::aboutToBeDestroyed, this, [this] {
        makeCurrent();
        cleanup();
        doneCurrent();
    });
    photoProgram_ = std::make_unique<QOpenGLShaderProgram>();
    photoProgram_->addShaderFromSourceCode(QOpenGLShader::Vertex, kPhotoVertex);
    photoProgram_->addShaderFromSourceCode(QOpenGLShader::Fragment, kPhotoFragment);
    photoProgram_->link();
    hairProgram_ = std::make_unique<QOpenGLShaderProgram>();
    hairProgram_->addShaderFromSourceCode(QOpenGLShader::Vertex, kHairVertex);
    hairProgram_->addShaderFromSourceCode(QOpenGLShader::Fragment, kHairFragment);
    hairProgram_->link();

    blitProgram_ = std::make_unique<QOpenGLShaderProgram>();
    blitProgram_->addShaderFromSourceCode(QOpenGLShader::Vertex, kBlitVertex);
    blitProgram_->addShaderFromSourceCode(QOpenGLShader::Fragment, kBlitFragment);
    blitProgram_->link();
    blitProgram_->bind();
    blitProgram_->setUniformValue("rect", -1.0f, -1.0f, 1.0f, 1.0f);
    blitProgram_->release();
    blitVao_.create();
    blitVbo_.create();
    blitVao_.bind();
    blitVbo_.bind();
    const float quad[12] = {-1, -1, 1, -1, 1, 1, -1, -1, 1, 1, -1, 1};
    blitVbo_.allocate(quad, sizeof quad);
    glEnableVertexAttribArray(0);
    glVertexAttribPointer(0, 2, GL_FLOAT, GL_FALSE, 2 * sizeof(float), nullptr);
    blitVao_.release();

    photoVao_.create();
    photoVbo_.create();
    for (HairBuffer* b : {&live_}) {
        b->vao.create();
        b->vbo.create();
        b->ibo.create();
        b->vao.bind();
        b->vbo.bind();
        b->ibo.bind();
        setHairAttributes();
        b->vao.release();
    }
    glReady_ = true;
    photoDirty_ = groomDirty_ = liveDirty_ = fullNext_ = true;
}

void HairCanvas::setHairAttributes() {
    // For the vertex array bound now, with the vertex buffer bound now.
    for (GLuint a = 0; a < 5; ++a) glEnableVertexAttribArray(a);
    glVertexAttribPointer(0, 3, GL_FLOAT, GL_FALSE, sizeof(HairVertex), reinterpret_cast<void*>(offsetof(HairVertex, p)));
    glVertexAttribPointer(1, 4, GL_INT_2_10_10_10_REV, GL_TRUE, sizeof(HairVertex), reinterpret_cast<void*>(offsetof(HairVertex, t)));
    glVertexAttribPointer(2, 1, GL_FLOAT, GL_FALSE, sizeof(HairVertex), reinterpret_cast<void*>(offsetof(HairVertex, side)));
    glVertexAttribPointer(3, 4, GL_UNSIGNED_BYTE, GL_TRUE, sizeof(HairVertex), reinterpret_cast<void*>(offsetof(HairVertex, colour)));
    glVertexAttribPointer(4, 4, GL_INT_2_10_10_10_REV, GL_TRUE, sizeof(HairVertex), reinterpret_cast<void*>(offsetof(HairVertex, n)));
}

void HairCanvas::resizeGL(int, int) { fullNext_ = true; }  // a new framebuffer: nothing kept

bool HairCanvas::updateLayerGains(const Groom& committed, const Groom* live) {
    // The renderer solves each photo-coloured hair's colour so the fur reproduces the photo
    // (pelt::calibrate_colours, a few cheap renders: too slow for every stroke). The preview
    // stands in with one RGB gain per layer: the photo's colour where the layer's hairs lie over
    // the preview's own shading of them (the same formula as the shader, at each hair's middle,
    // unshadowed), summed over at most 20 000 hairs. Layers that take no colour from the photo,
    // or documents that do not calibrate, keep 1. The stroke being drawn counts too (`live`): a
    // first stroke on a layer is drawn in its final colours while it grows, not in uncalibrated
    // ones that change at the release.
    const Document& doc = session_->document();
    const Image& photo = session_->photo();
    const LightRig& rig = session_->lights();
    std::array<QVector3D, kShadedLayers> gain;
    gain.fill(QVector3D(1, 1, 1));
    const std::size_t live_n = live ? live->size() : 0, total = committed.size() + live_n;
    gainHairs_ = total;
    std::vector<std::array<double, 6>> sums(kShadedLayers, std::array<double, 6>{});
    const bool calibrates = doc.lights.calibrate && !photo.empty();
    const std::size_t step = std::max<std::size_t>(1, total / 20000);
    const float ambient = doc.render.scattering == Scattering::Single ? 1.0f : kPreviewDualAmbient;
    for (std::size_t i = 0; calibrates && i < total; i += step) {
        const bool in_live = i >= committed.size();
        const Groom& g = in_live ? *live : committed;
        const std::size_t h = in_live ? i - committed.size() : i;
        const std::size_t l = g.layer[h];
        if (l >= doc.layers.size() || l >= std::size_t(kShadedLayers) || !layer_uses_photo_colour(doc.layers[l])) continue;
        const int s = g.segments[h] / 2;
        const Cubic cu = g.segment(h, s);
        const float t = g.segments[h] % 2 ? 0.5f : 0.0f;
        const P3 p = cu.eval(t), T = cu.derivative(t);
        const int x = int(p.x), y = int(p.y);
        if (x < 0 || y < 0 || x >= photo.width() || y >= photo.height()) continue;
        const float* q = photo.pixel(x, y);
        if (q[3] <= 1e-3f) continue;
        const Rgb rc = g.root_rgb(h), tc = g.tip_rgb(h);
        const Rgb albedo{0.5f * (rc.r + tc.r), 0.5f * (rc.g + tc.g), 0.5f * (rc.b + tc.b)};
        const KajiyaKayParams kk = kajiya_kay_params(doc.layers[l].shading);
        double got[3] = {albedo.r * rig.ambient.r * ambient, albedo.g * rig.ambient.g * ambient, albedo.b * rig.ambient.b * ambient};
        for (const Light& li : rig.lights) {
            if (li.added) continue;  // an added light brightens the fur on top of the photo's look
            const Rgb k = kajiya_kay(T, li.direction, {0, 0, 1}, g.root_normal(h), albedo, kk);
            got[0] += li.colour.r * k.r * 0.318309886;
            got[1] += li.colour.g * k.g * 0.318309886;
            got[2] += li.colour.b * k.b * 0.318309886;
        }
        const double want[3] = {q[0] / q[3], q[1] / q[3], q[2] / q[3]};
        for (int k = 0; k < 3; ++k) {
            sums[l][k] += want[k];
            sums[l][3 + k] += std::min(1.0, got[k]);  // the shader clamps
        }
    }
    for (int l = 0; l < kShadedLayers; ++l)
        if (sums[l][3] + sums[l][4] + sums[l][5] > 0)
            gain[std::size_t(l)] = QVector3D(float(std::clamp(sums[l][0] / std::max(1e-9, sums[l][3]), 0.25, 4.0)),
                                             float(std::clamp(sums[l][1] / std::max(1e-9, sums[l][4]), 0.25, 4.0)),
                                             float(std::clamp(sums[l][2] / std::max(1e-9, sums[l][5]), 0.25, 4.0)));
    bool changed = false;
    for (int l = 0; l < kShadedLayers; ++l)
        changed = changed || (gain[std::size_t(l)] - layerGain_[std::size_t(l)]).length() > 0.02f * layerGain_[std::size_t(l)].length();
    layerGain_ = gain;
    return changed;
}

void HairCanvas::uploadHoldouts() {
    const std::shared_ptr<const Growth> g = session_->growth();
    holdoutGrowth_ = g.get();
    holdoutSlice_.clear();
    if (holdoutTexture_) glDeleteTextures(1, &holdoutTexture_);
    holdoutTexture_ = 0;
    if (!g) return;
    const Scene& s = g->scene;
    std::vector<const Image*> planes;
    for (const Image& h : s.holdouts) {
        holdoutSlice_.push_back(h.empty() ? -1 : int(planes.size()));
        if (!h.empty()) planes.push_back(&h);
    }
    // Slice 0 always exists: the sampler of a layer without a holdout needs a texture bound (one
    // texel when no layer has a holdout: nothing samples it, and a 24 MP slice took 0.18 s).
    const int W = planes.empty() ? 1 : std::max(1, s.photo.width()), H = planes.empty() ? 1 : std::max(1, s.photo.height());
    const std::size_t n = std::max<std::size_t>(1, planes.size());
    std::vector<unsigned char> bytes(std::size_t(W) * H * n, 0);
    for (std::size_t k = 0; k < planes.size(); ++k)
        for (std::size_t i = 0; i < planes[k]->pixel_count(); ++i)
            bytes[k * std::size_t(W) * H + i] = static_cast<unsigned char>(std::lround(255.0f * std::clamp(planes[k]->data()[i], 0.0f, 1.0f)));
    glGenTextures(1, &holdoutTexture_);
    glBindTexture(GL_TEXTURE_2D_ARRAY, holdoutTexture_);
    glPixelStorei(GL_UNPACK_ALIGNMENT, 1);
    glTexImage3D(GL_TEXTURE_2D_ARRAY, 0, GL_R8, W, H, GLsizei(n), 0, GL_RED, GL_UNSIGNED_BYTE, bytes.data());
    glTexParameteri(GL_TEXTURE_2D_ARRAY, GL_TEXTURE_MIN_FILTER, GL_NEAREST);
    glTexParameteri(GL_TEXTURE_2D_ARRAY, GL_TEXTURE_MAG_FILTER, GL_NEAREST);
    glTexParameteri(GL_TEXTURE_2D_ARRAY, GL_TEXTURE_WRAP_S, GL_CLAMP_TO_EDGE);
    glTexParameteri(GL_TEXTURE_2D_ARRAY, GL_TEXTURE_WRAP_T, GL_CLAMP_TO_EDGE);
    glBindTexture(GL_TEXTURE_2D_ARRAY, 0);
    markStale({});  // the fur drawn before hid other pixels
}

namespace {

// The photo as 8-bit RGBA and its mipmap chain (each level the 2 x 2 box average of the one above,
// rounded, as glGenerateMipmap makes it), for a texture uploaded over frames.
std::vector<QImage> photo_pyramid(const Image& photo) {
    std::vector<QImage> levels;
    levels.push_back(to_qimage(photo).convertToFormat(QImage::Format_RGBA8888));
    while (levels.back().width() > 1 || levels.back().height() > 1) {
        const QImage& a = levels.back();
        const int w = std::max(1, a.width() / 2), h = std::max(1, a.height() / 2);
        QImage b(w, h, QImage::Format_RGBA8888);
        for (int y = 0; y < h; ++y) {
            const uchar* r0 = a.constScanLine(std::min(2 * y, a.height() - 1));
            const uchar* r1 = a.constScanLine(std::min(2 * y + 1, a.height() - 1));
            uchar* o = b.scanLine(y);
            for (int x = 0; x < w; ++x) {
                const int x0 = 4 * std::min(2 * x, a.width() - 1), x1 = 4 * std::min(2 * x + 1, a.width() - 1);
                for (int c = 0; c < 4; ++c) o[4 * x + c] = uchar((r0[x0 + c] + r0[x1 + c] + r1[x0 + c] + r1[x1 + c] + 2) / 4);
            }
        }
        levels.push_back(std::move(b));
    }
    return levels;
}

// Bytes of the photo's levels uploaded a frame: 32 MB, about 2.5 ms under llvmpipe.
constexpr std::size_t kPhotoUploadBytes = std::size_t(32) << 20;
// Photos up to this many pixels are converted and uploaded at once, in the frame that needs them.
constexpr std::size_t kPhotoAtOnce = std::size_t(2) << 20;

}  // namespace

void HairCanvas::dropPhotoTexture(GLuint& texture) {
    if (texture) glDeleteTextures(1, &texture);
    texture = 0;
}

void HairCanvas::uploadPhoto() {
    photoDirty_ = false;
    dropPhotoTexture(photoTexture_);
    dropPhotoTexture(photoNext_);
    photoPyramid_.clear();
    photoPending_ = false;
    const Image& photo = session_->photo();
    if (photo.empty()) return;
    photoPending_ = true;
    if (photo.pixel_count() <= kPhotoAtOnce) {
        // A photo of a few megapixels is ready in a few milliseconds, before a stroke begun at once
        // would wait for it (the fur is drawn over the photo).
        photoPyramid_ = photo_pyramid(photo);
        photoLevel_ = photoRow_ = 0;
        allocatePhotoTexture();
        continuePhotoUpload(std::numeric_limits<std::size_t>::max());
    } else {
        // The conversion and the mipmaps on a worker (it keeps the growth, so the photo, alive);
        // the frames go on meanwhile and upload the levels when they are ready.
        const std::shared_ptr<const Growth> growth = session_->growth();
        photoLevels_ = QtConcurrent::run([growth]() { return photo_pyramid(growth->scene.photo); });
    }
    const float w = float(photo.width()), h = float(photo.height());
    const float quad[12] = {0, 0, w, 0, w, h, 0, 0, w, h, 0, h};
    photoVao_.bind();
    photoVbo_.bind();
    photoVbo_.allocate(quad, sizeof quad);
    glEnableVertexAttribArray(0);
    glVertexAttribPointer(0, 2, GL_FLOAT, GL_FALSE, 2 * sizeof(float), nullptr);
    photoVao_.release();
}

void HairCanvas::allocatePhotoTexture() {
    const QImage& top = photoPyramid_.front();
    // Immutable storage for every level, then the rows a few megabytes a frame. (Reserving
    // the storage is what is left of the photo's upload in one frame: llvmpipe touches all
    // of it, 0.3 s for a 24 MP photo's 128 MB; the rows then take 0.6 ms an 8 MB slice.)
    glGenTextures(1, &photoNext_);
    glBindTexture(GL_TEXTURE_2D, photoNext_);
    context()->extraFunctions()->glTexStorage2D(GL_TEXTURE_2D, GLsizei(photoPyramid_.size()), GL_RGBA8, top.width(), top.height());
    glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MIN_FILTER, GL_LINEAR_MIPMAP_LINEAR);
    glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MAG_FILTER, GL_LINEAR);
    glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_WRAP_S, GL_CLAMP_TO_EDGE);
    glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_WRAP_T, GL_CLAMP_TO_EDGE);
}

bool HairCanvas::continuePhotoUpload(std::size_t budget) {
    if (!photoPending_) return true;
    if (photoPyramid_.empty()) {
        if (!photoLevels_.isFinished()) return false;
        photoPyramid_ = photoLevels_.result();
        photoLevels_ = {};
        photoLevel_ = photoRow_ = 0;
        allocatePhotoTexture();
    }
    glBindTexture(GL_TEXTURE_2D, photoNext_);
    glPixelStorei(GL_UNPACK_ALIGNMENT, 4);
    while (photoLevel_ < int(photoPyramid_.size()) && budget > 0) {
        const QImage& l = photoPyramid_[std::size_t(photoLevel_)];
        const std::size_t row_bytes = std::size_t(l.bytesPerLine());
        const int rows = int(std::clamp<std::size_t>(budget / row_bytes, 1, std::size_t(l.height() - photoRow_)));
        glTexSubImage2D(GL_TEXTURE_2D, photoLevel_, 0, photoRow_, l.width(), rows, GL_RGBA, GL_UNSIGNED_BYTE, l.constScanLine(photoRow_));
        budget -= std::min(budget, std::size_t(rows) * row_bytes);
        photoRow_ += rows;
        if (photoRow_ >= l.height()) {
            ++photoLevel_;
            photoRow_ = 0;
        }
    }
    glBindTexture(GL_TEXTURE_2D, 0);
    if (photoLevel_ < int(photoPyramid_.size())) return false;
    dropPhotoTexture(photoTexture_);
    photoTexture_ = std::exchange(photoNext_, 0u);
    photoPyramid_.clear();
    photoPending_ = false;
    return true;
}

// Ribbon vertices (and, with idx, strip indices) for hairs [from, to), indices counted from `base`.
void build_hairs(const Groom& g, std::size_t from, std::size_t to, GLuint base, std::vector<HairVertex>& verts, std::vector<GLuint>* idx, int stride) {
    const std::size_t k = std::size_t(std::max(1, stride));
    verts.reserve(verts.size() + (to - from) / k * 8);
    if (idx) idx->reserve(idx->size() + (to - from) / k * 9);
    for (std::size_t h = (from + k - 1) / k * k; h < to; h += k) {
        const int n = g.segments[h];
        const Rgb rc = g.root_rgb(h), tc = g.tip_rgb(h);
        const unsigned char layer = static_cast<unsigned char>(std::min<int>(g.layer[h], 255));
        const P3 nr = g.root_normal(h);
        const std::uint32_t normal = pack_snorm10(nr.x, nr.y, nr.z);
        const HairPoint* cp = &g.points[g.first[h]];
        for (int s = 0; s < n; ++s) {
            const Cubic cu = g.segment(h, s);
            const int samples = s + 1 == n ? 4 : 3;  // t = 0, 1/3, 2/3 (and 1 at the tip)
            for (int k = 0; k < samples; ++k) {
                const float t = float(k) / 3.0f, u = 1.0f - t;
                const P3 p = cu.eval(t);
                P3 d = cu.derivative(t);
                const float dl = std::sqrt(d.x * d.x + d.y * d.y + d.z * d.z);
                d = dl > 1e-12f ? P3{d.x / dl, d.y / dl, d.z / dl} : P3{1, 0, 0};
                const HairPoint* q = cp + 3 * s;
                const float r = q[0].radius * u * u * u + 3 * q[1].radius * u * u * t + 3 * q[2].radius * u * t * t +
                                q[3].radius * t * t * t;
                const float f = (float(s) + t) / float(n);
                const unsigned char c[4] = {pelt::linear_to_srgb8(rc.r + (tc.r - rc.r) * f), pelt::linear_to_srgb8(rc.g + (tc.g - rc.g) * f),
                                            pelt::linear_to_srgb8(rc.b + (tc.b - rc.b) * f), layer};
                const std::uint32_t tangent = pack_snorm10(d.x, d.y, d.z);
                for (float side : {r, -r}) {
                    HairVertex v{{p.x, p.y, p.z}, tangent, normal, {c[0], c[1], c[2], c[3]}, side};
                    if (idx) idx->push_back(base + GLuint(verts.size()));
                    verts.push_back(v);
                }
            }
        }
        if (idx) idx->push_back(kRestart);
    }
}

void HairCanvas::bufferData(QOpenGLBuffer& buffer, GLenum target, std::size_t bytes, const void* data) {
    // glBufferData with a size_t size (QOpenGLBuffer::allocate takes an int: 2 GB at most).
    buffer.bind();
    glBufferData(target, GLsizeiptr(bytes), data, GL_STATIC_DRAW);
}

namespace {
// Bounds (image pixels) of ribbon vertices, their half widths included; empty for none.
QRectF vertex_bounds(const std::vector<HairVertex>& verts) {
    float x0 = std::numeric_limits<float>::max(), y0 = x0, x1 = -x0, y1 = -x0;
    for (const HairVertex& v : verts) {
        x0 = std::min(x0, v.p[0] - std::fabs(v.side));
        x1 = std::max(x1, v.p[0] + std::fabs(v.side));
        y0 = std::min(y0, v.p[1] - std::fabs(v.side));
        y1 = std::max(y1, v.p[1] + std::fabs(v.side));
    }
    return verts.empty() ? QRectF() : QRectF(QPointF(x0, y0), QPointF(x1, y1));
}

// Vertices of hair h as build_hairs makes them: two per sample, 3 samples a segment and the tip.
inline std::size_t hair_vertices(const Groom& g, std::size_t h) { return 2 * (3 * std::size_t(g.segments[h]) + 1); }
}  // namespace

HairCanvas::HairBuffer& HairCanvas::newChunk(std::size_t vcap, std::size_t icap) {
    auto c = std::make_unique<HairBuffer>();
    c->vao.create();
    c->vbo.create();
    c->ibo.create();
    c->vao.bind();
    bufferData(c->vbo, GL_ARRAY_BUFFER, vcap * sizeof(HairVertex), nullptr);
    bufferData(c->ibo, GL_ELEMENT_ARRAY_BUFFER, icap * sizeof(GLuint), nullptr);
    setHairAttributes();
    c->vao.release();
    c->vcap = vcap;
    c->icap = icap;
    if (!committed_.empty()) c->firstHair = committed_.back()->firstHair + committed_.back()->hairs;
    committed_.push_back(std::move(c));
    return *committed_.back();
}

void HairCanvas::destroyBuffer(HairBuffer& b) {
    b.vao.destroy();
    b.vbo.destroy();
    b.ibo.destroy();
    b.indices = 0;
    b.vertices = b.hairs = b.indexedHairs = 0;
    b.runs.clear();
}

namespace {
// A fixed pseudo-random rank of a hair (the splitmix64 finalizer): hairs of a cell sorted by it
// make any prefix an even sample of the cell, whatever order the groom grew them in.
inline std::uint32_t hair_rank(std::size_t h) {
    std::uint64_t z = std::uint64_t(h) + 0x9e3779b97f4a7c15ull;
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ull;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebull;
    return std::uint32_t((z ^ (z >> 31)) >> 32);
}
constexpr float kCell = 32.0f;                // image px: the cells hairs are bucketed in
constexpr std::size_t kUploadChunk = 1 << 17;  // hairs per chunk of a whole groom's upload
constexpr std::size_t kBuildSlice = 1 << 14;   // hairs the upload's worker builds between looks for a cancel
constexpr std::size_t kMaxTiles = 96;          // 2 MB each: 192 MB
}  // namespace

void HairCanvas::indexRun(HairBuffer& c, const Groom& g, std::size_t to) {
    // The chunk's hairs not yet in a run, from c.firstHair + c.indexedHairs to `to`, become one.
    std::size_t firstVertex = 0;
    int firstIndex = 0;
    if (!c.runs.empty()) {
        const Run& p = c.runs.back();
        firstVertex = p.firstVertex + std::size_t(p.indices) - p.hairs;
        firstIndex = p.firstIndex + p.indices;
    }
    std::vector<GLuint> idx;
    Run r = makeRun(g, c.firstHair + c.indexedHairs, to, firstVertex, firstIndex, gridCols_, gridRows_, idx);
    c.vao.bind();
    c.ibo.bind();
    glBufferSubData(GL_ELEMENT_ARRAY_BUFFER, GLintptr(std::size_t(r.firstIndex) * sizeof(GLuint)), GLsizeiptr(idx.size() * sizeof(GLuint)),
                    idx.data());
    c.vao.release();
    c.indices = r.firstIndex + r.indices;
    c.indexedHairs = to - c.firstHair;
    c.runs.push_back(std::move(r));
}

HairCanvas::Run HairCanvas::makeRun(const Groom& g, std::size_t firstHair, std::size_t to, std::size_t firstVertex, int firstIndex, int cols,
                                    int rows, std::vector<GLuint>& idx, const std::atomic<bool>* cancel) {
    const auto cancelled = [cancel] { return cancel && cancel->load(std::memory_order_relaxed); };
    // Their indices sorted by cell, then by rank within the cell.
    Run r;
    r.firstHair = firstHair;
    r.hairs = to - firstHair;
    r.firstVertex = firstVertex;
    r.firstIndex = firstIndex;
    const std::size_t n = r.hairs;
    std::vector<std::uint32_t> vstart(n);
    std::vector<std::pair<std::uint64_t, std::uint32_t>> order(n);
    std::uint32_t v = 0;
    for (std::size_t i = 0; i < n; ++i) {
        if (i % 8192 == 0 && cancelled()) return r;
        const std::size_t h = r.firstHair + i;
        vstart[i] = v;
        v += std::uint32_t(hair_vertices(g, h));
        const P3 p = g.root(h);
        const int cx = std::clamp(int(std::floor(p.x / kCell)), 0, cols - 1);
        const int cy = std::clamp(int(std::floor(p.y / kCell)), 0, rows - 1);
        order[i] = {(std::uint64_t(std::uint32_t(cy * cols + cx)) << 32) | hair_rank(h), std::uint32_t(i)};
    }
    std::sort(order.begin(), order.end());
    idx.clear();
    idx.reserve(std::size_t(v) + n);
    for (std::size_t a = 0; a < n;) {
        if (cancelled()) return r;
        const std::uint32_t cell = std::uint32_t(order[a].first >> 32);
        std::size_t b = a;
        while (b < n && std::uint32_t(order[b].first >> 32) == cell) ++b;
        CellRange cr;
        cr.cell = int(cell);
        cr.first = int(idx.size());
        cr.hairs = int(b - a);
        float x0 = 1e30f, y0 = 1e30f, x1 = -1e30f, y1 = -1e30f;
        float rx0 = 1e30f, ry0 = 1e30f, rx1 = -1e30f, ry1 = -1e30f;  // its roots
        double len = 0, width = 0;
        for (std::size_t k = a; k < b; ++k) {
            const std::size_t i = order[k].second, h = r.firstHair + i;
            const P3 root = g.root(h);
            rx0 = std::min(rx0, root.x);
            rx1 = std::max(rx1, root.x);
            ry0 = std::min(ry0, root.y);
            ry1 = std::max(ry1, root.y);
            const GLuint base = GLuint(r.firstVertex + vstart[i]);
            const std::size_t nv = hair_vertices(g, h);
            for (std::size_t q = 0; q < nv; ++q) idx.push_back(base + GLuint(q));
            idx.push_back(kRestart);
            const HairPoint* cp = &g.points[g.first[h]];
            const int np = 3 * g.segments[h] + 1;
            for (int q = 0; q < np; ++q) {
                x0 = std::min(x0, cp[q].x - cp[q].radius);
                x1 = std::max(x1, cp[q].x + cp[q].radius);
                y0 = std::min(y0, cp[q].y - cp[q].radius);
                y1 = std::max(y1, cp[q].y + cp[q].radius);
            }
            len += double(g.length(h));
            width += 2.0 * double(cp[0].radius);
            // Indices of the first ceil(m / 2^l) hairs, for each level l.
            const std::size_t m = k - a + 1;
            for (int l = 0; l < kLods; ++l)
                if (m == (std::size_t(cr.hairs) + (std::size_t(1) << l) - 1) >> l) cr.count[l] = int(idx.size()) - cr.first;
        }
        cr.length = float(len / double(cr.hairs));
        // The area its roots cover (a stroke may cross a corner of the cell), for their density.
        cr.area = std::clamp((rx1 - rx0 + 1.0f) * (ry1 - ry0 + 1.0f), 16.0f, kCell * kCell);
        cr.width = float(width / double(cr.hairs));
        cr.bounds = QRectF(QPointF(x0, y0), QPointF(x1, y1)).adjusted(-1, -1, 1, 1);  // the shader's min width
        r.bounds = r.bounds.united(cr.bounds);
        r.cells.push_back(cr);
        a = b;
    }
    r.indices = int(idx.size());
    return r;
}

QRectF HairCanvas::appendCommitted(const Groom& g, std::size_t to, bool close) {
    // The committed hairs live in chunks, each its own vertex and index buffers: a stroke that does
    // not fit the last chunk's room gets a chunk of its own, so nothing is ever copied.
    const std::size_t from = drawnHairs_;
    std::size_t needV = 0;
    for (std::size_t h = from; h < to; ++h) needV += hair_vertices(g, h);
    const std::size_t needI = needV + (to - from);
    HairBuffer* c = committed_.empty() ? nullptr : committed_.back().get();
    if (!c || c->vertices + needV > c->vcap || c->vertices + c->hairs + needI > c->icap) {
        if (c && c->indexedHairs < c->hairs) indexRun(*c, g, c->firstHair + c->hairs);
        // A stroke's own chunk: room for a sixteenth of all so far, up to 1 M (a big buffer costs
        // to allocate, under llvmpipe as elsewhere).
        std::size_t all = 0;
        for (const auto& k : committed_) all += std::size_t(k->indices);
        const std::size_t room = std::clamp<std::size_t>(all / 16, 1 << 18, 1 << 20);
        c = &newChunk(needV + room, needI + room + room / 6);
    }
    std::vector<HairVertex> verts;
    build_hairs(g, from, to, GLuint(c->vertices), verts, nullptr);
    c->vao.bind();
    c->vbo.bind();
    glBufferSubData(GL_ARRAY_BUFFER, GLintptr(c->vertices * sizeof(HairVertex)), GLsizeiptr(verts.size() * sizeof(HairVertex)), verts.data());
    c->vao.release();
    c->vertices += verts.size();
    c->hairs += to - from;
    drawnHairs_ = to;
    if (!close || c->indexedHairs == c->hairs) return {};
    indexRun(*c, g, to);
    return c->runs.back().bounds;
}

HairCanvas::UploadWork::Chunk HairCanvas::UploadWork::build(const Groom& g, std::size_t from, std::size_t end, int cols, int rows,
                                                            const std::atomic<bool>* cancel) {
    Chunk c;
    c.from = from;
    c.to = std::min(end, from + kUploadChunk);
    std::size_t nv = 0;
    for (std::size_t h = c.from; h < c.to; ++h) nv += hair_vertices(g, h);
    c.verts.reserve(nv);
    for (std::size_t a = from; a < c.to; a += kBuildSlice) {
        if (cancel && cancel->load(std::memory_order_relaxed)) return c;
        build_hairs(g, a, std::min(c.to, a + kBuildSlice), 0, c.verts, nullptr);
    }
    c.run = HairCanvas::makeRun(g, c.from, c.to, 0, 0, cols, rows, c.idx, cancel);
    return c;
}

// The groom is read only here; stop() is called before it changes.
void HairCanvas::UploadWork::run(const Groom& g, std::size_t from, std::size_t end, int cols, int rows) {
    try {
        while (from < end) {
            {
                std::unique_lock lock(m);
                cv.wait(lock, [&] { return cancelled || (ready.size() < kAhead && (holdAfter == 0 || built < holdAfter)); });
                if (cancelled) return;
            }
            Chunk c = build(g, from, end, cols, rows, &cancelled);
            if (cancelled.load(std::memory_order_relaxed)) return;
            from = c.to;
            std::lock_guard lock(m);
            ready.push_back(std::move(c));
            ++built;
        }
    } catch (const std::bad_alloc&) {
        // The chunk being built is gone; what is ready stays, and the frames build the rest
        // themselves, a chunk a frame, as before there was a worker.
        std::lock_guard lock(m);
        failed = true;
    }
}

void HairCanvas::uploadCommitted(const Groom& g) {
    // Every hair anew: built on a worker and uploaded a chunk at a time over the next frames
    // (continueUpload), the tiles kept as they were until it is done.
    stopUploadWorker();
    dropTileJob();
    finishCommit(false);
    for (auto& c : committed_) destroyBuffer(*c);
    committed_.clear();
    drawnHairs_ = 0;
    const Image& photo = session_->photo();
    gridCols_ = std::max(1, int(std::ceil(float(std::max(1, photo.width())) / kCell)));
    gridRows_ = std::max(1, int(std::ceil(float(std::max(1, photo.height())) / kCell)));
    uploading_ = g.size() > 0;
    if (uploading_) startUploadWorker(g);
}

void HairCanvas::startUploadWorker(const Groom& g) {
    stopUploadWorker();
    upload_ = std::make_unique<UploadWork>();
    UploadWork* w = upload_.get();
    w->holdAfter = holdAfter_;
    w->thread = std::thread([w, &g, from = drawnHairs_, end = g.size(), cols = gridCols_, rows = gridRows_] { w->run(g, from, end, cols, rows); });
}

void HairCanvas::stopUploadWorker() {
    uploadPoll_.stop();
    if (!upload_) return;
    upload_->stop();
    upload_.reset();
}

bool HairCanvas::waitingForWorker() const { return uploading_ && upload_ && upload_->nothingToTake(); }

void HairCanvas::holdUpload(std::size_t chunks) {
    holdAfter_ = chunks;
    if (!upload_) return;
    {
        std::lock_guard lock(upload_->m);
        upload_->holdAfter = chunks;
    }
    upload_->cv.notify_all();
}

bool HairCanvas::continueUpload(const Groom& g, double budgetMs) {
    QElapsedTimer t;
    t.start();
    // Stopped by a change of the groom that did not start the upload again: on from here.
    if (!upload_ && drawnHairs_ < g.size()) startUploadWorker(g);
    while (drawnHairs_ < g.size()) {
        UploadWork::Chunk c;
        bool failed = false;
        {
            std::lock_guard lock(upload_->m);
            failed = upload_->failed;
            if (!upload_->ready.empty()) {
                c = std::move(upload_->ready.front());
                upload_->ready.pop_front();
            } else if (!failed) {
                break;
            }
        }
        upload_->cv.notify_all();
        if (c.to == 0) c = UploadWork::build(g, drawnHairs_, g.size(), gridCols_, gridRows_, nullptr);  // the worker ran out of memory
        Q_ASSERT(c.from == drawnHairs_);
        // Its own GL chunk; the last one keeps an eighth of its size free, up to 2 M vertices,
        // so that typical strokes fit.
        std::size_t vcap = c.verts.size(), icap = c.idx.size();
        if (c.to == g.size()) {
            const std::size_t room = std::clamp<std::size_t>(icap / 8, 1 << 18, 1 << 21);
            vcap += room;
            icap += room + room / 6;
        }
        HairBuffer& b = newChunk(vcap, icap);
        b.vao.bind();
        b.vbo.bind();
        glBufferSubData(GL_ARRAY_BUFFER, 0, GLsizeiptr(c.verts.size() * sizeof(HairVertex)), c.verts.data());
        b.ibo.bind();
        glBufferSubData(GL_ELEMENT_ARRAY_BUFFER, 0, GLsizeiptr(c.idx.size() * sizeof(GLuint)), c.idx.data());
        b.vao.release();
        b.vertices = c.verts.size();
        b.hairs = b.indexedHairs = c.to - c.from;
        b.indices = c.run.indices;
        b.runs.push_back(std::move(c.run));
        drawnHairs_ = c.to;
        ++workerChunks_;
        if (double(t.nsecsElapsed()) * 1e-6 > budgetMs) break;
    }
    if (drawnHairs_ < g.size()) {
        if (upload_->nothingToTake()) uploadPoll_.start();  // a frame once the next chunk is in
        return false;
    }
    stopUploadWorker();
    uploading_ = false;
    markStale({});
    return true;
}

QRectF HairCanvas::truncateCommitted(const Groom& g) {
    // The groom lost its last hairs: chunks and runs past them go, a run cut short is indexed
    // again from its remaining hairs. Returns where the removed hairs were.
    const std::size_t n = g.size();
    QRectF gone;
    dropTileJob();  // its draws name runs that change
    finishCommit(false);
    while (!committed_.empty() && committed_.back()->firstHair >= n) {
        for (const Run& r : committed_.back()->runs) gone = gone.united(r.bounds);
        destroyBuffer(*committed_.back());
        committed_.pop_back();
    }
    drawnHairs_ = n;
    if (committed_.empty()) return gone;
    HairBuffer& c = *committed_.back();
    while (!c.runs.empty() && c.runs.back().firstHair >= n) {
        gone = gone.united(c.runs.back().bounds);
        c.runs.pop_back();
    }
    c.hairs = n - c.firstHair;
    c.indexedHairs = c.runs.empty() ? 0 : c.runs.back().firstHair + c.runs.back().hairs - c.firstHair;
    c.indices = c.runs.empty() ? 0 : c.runs.back().firstIndex + c.runs.back().indices;
    if (c.indexedHairs > c.hairs) {
        // The last run lost some of its hairs: indexed again; the cells whose hairs changed are
        // what the removed ones covered.
        const Run old = std::move(c.runs.back());
        c.runs.pop_back();
        c.indexedHairs = old.firstHair - c.firstHair;
        indexRun(c, g, n);
        const Run& now = c.runs.back();
        std::size_t j = 0;
        for (const CellRange& oc : old.cells) {
            while (j < now.cells.size() && now.cells[j].cell < oc.cell) ++j;
            if (j >= now.cells.size() || now.cells[j].cell != oc.cell || now.cells[j].hairs != oc.hairs) gone = gone.united(oc.bounds);
        }
    }
    c.vertices = c.runs.empty() ? 0 : c.runs.back().firstVertex + std::size_t(c.runs.back().indices) - c.runs.back().hairs;
    return gone;
}

// Tiles ---------------------------------------------------------------------------------------

double HairCanvas::tileScale() const { return scale_ * devicePixelRatioF(); }

QRect HairCanvas::visibleTiles(double s) const {
    const Image& photo = session_->photo();
    const QRectF view = QRectF(toImage(QPointF(0, 0)), toImage(QPointF(width(), height()))).intersected(QRectF(0, 0, photo.width(), photo.height()));
    if (view.isEmpty() || s <= 0) return {};
    const int ix0 = int(std::floor(view.left() * s / kTile)), iy0 = int(std::floor(view.top() * s / kTile));
    const int ix1 = int(std::floor((view.right() * s - 1e-6) / kTile)), iy1 = int(std::floor((view.bottom() * s - 1e-6) / kTile));
    return QRect(QPoint(ix0, iy0), QPoint(std::max(ix0, ix1), std::max(iy0, iy1)));
}

QRectF HairCanvas::tileOnScreen(const FurTile& t) const {
    const double dpr = devicePixelRatioF();
    const QRectF im = t.image();
    return {toWidget(im.topLeft()) * dpr, im.size() * scale_ * dpr};
}

void HairCanvas::evictTiles() {
    // The least recently shown tile that this frame does not show.
    while (tiles_.size() >= kMaxTiles) {
        auto oldest = tiles_.end();
        for (auto it = tiles_.begin(); it != tiles_.end(); ++it)
            if ((*it)->used != frameNo_ && (oldest == tiles_.end() || (*it)->used < (*oldest)->used)) oldest = it;
        if (oldest == tiles_.end()) return;
        if (job_.tile == oldest->get()) dropTileJob();
        for (const CommitTarget& ct : commit_.targets)
            if (ct.tile == oldest->get()) {
                finishCommit(false);
                break;
            }
        if ((*oldest)->fbo && spareFbos_.size() < 4) spareFbos_.push_back(std::move((*oldest)->fbo));
        tiles_.erase(oldest);
    }
}

HairCanvas::FurTile& HairCanvas::tileAt(double s, int ix, int iy) {
    for (auto& t : tiles_)
        if (t->scale == s && t->ix == ix && t->iy == iy) return *t;
    evictTiles();
    auto t = std::make_unique<FurTile>();
    t->scale = s;
    t->ix = ix;
    t->iy = iy;
    tiles_.push_back(std::move(t));  // its framebuffer comes with its first picture
    return *tiles_.back();
}

void HairCanvas::markStale(const QRectF& image) {
    // A tile keeps the image area to draw again (whole when the change covers it, or several
    // changes do); its redraw clears that area alone and draws the hairs reaching into it.
    for (auto& t : tiles_) markStale(*t, image);
}

void HairCanvas::markStale(FurTile& t, const QRectF& image) {
    const QRectF ti = t.image();
    if (!image.isNull() && !ti.intersects(image)) return;
    const bool whole = image.isNull() || image.contains(ti) || (t.stale && t.dirty.isNull());
    t.dirty = whole ? QRectF() : t.stale ? t.dirty.united(image.intersected(ti)) : image.intersected(ti);
    t.stale = true;
    pendingTiles_ = std::max(pendingTiles_, 1);  // not settled until a frame has looked (renderTiles counts them)
    if (job_.tile == &t) dropTileJob();  // begun on what is now out of date
    for (const CommitTarget& ct : commit_.targets)
        if (ct.tile == &t) {
            finishCommit(false);
            break;
        }
}

void HairCanvas::invalidateFurCache() {
    markStale({});
    update();
}

void HairCanvas::planRun(HairBuffer& c, const Run& r, const QRectF& image, double s, std::vector<TileDraw>& out) const {
    // The run's cells that reach into `image`, each at its level of detail: where the cell's hair
    // is more than 2 kLayers deep in fragments, every 2^l-th hair (a prefix of its ranked hairs)
    // stands in, widened by b so that its expected opacity stays (opaque-equivalent layers
    // n w L / A, w the root width, go to n w L b / (2^l A)); b only as far as the widened hair
    // stays under a screen pixel (where width is alpha) or 25 % over its width. Its two passes
    // (drawHairs): the opaque parts of all its cells, then the faint ones.
    if (!r.bounds.intersects(image)) return;
    // 96 keeps the picture within 1 % in brightness of every hair drawn on the tests' dense fill;
    // 24 or 48 drew half the hairs again but shifted it by 4-5 % (tests/app/test_canvas_tiles).
    constexpr double kLayers = 96.0;
    const double px = s / devicePixelRatioF();  // screen px per image px, as the shader's pxPerImage
    const std::size_t start = out.size();
    for (const CellRange& cell : r.cells) {
        if (!cell.bounds.intersects(image)) continue;
        int level = 0;
        float boost = 1.0f;
        if (lod_) {
            const double w = std::max(1e-3, double(cell.width)), area = double(cell.area);
            const double opaque = double(cell.hairs) * w * double(cell.length) / area;
            const double frags = double(cell.hairs) * double(cell.length) * std::max(w * px, 1.0) / (area * px);
            for (int l = 1; l < kLods; ++l) {
                const double k = double(1 << l);
                if (frags / k < kLayers) break;
                const double b = std::max(1.0, k * std::min(1.0, kLayers / opaque));
                if (w * px * b > 1.0 && b > 1.25) break;
                level = l;
                boost = float(b);
            }
        }
        out.push_back({&c, r.firstIndex + cell.first, cell.count[level], boost, 0, std::size_t((cell.hairs + (1 << level) - 1) >> level)});
    }
    const std::size_t end = out.size();
    for (std::size_t i = start; i < end; ++i) {
        TileDraw d = out[i];
        d.pass = 1;
        out.push_back(d);
    }
}

// Depth-tested, premultiplied "over", strips restarted: how hairs are drawn into any layer.
void HairCanvas::hairState() {
    glEnable(GL_DEPTH_TEST);
    glDepthFunc(GL_LEQUAL);
    glEnable(GL_BLEND);
    glBlendFunc(GL_ONE, GL_ONE_MINUS_SRC_ALPHA);
    glEnable(GL_PRIMITIVE_RESTART);
    glPrimitiveRestartIndex(kRestart);
}

void HairCanvas::beginTileDraws(const FurTile& t) {
    // The GL state and uniforms for drawing into tile t (its framebuffer bound by the caller).
    glViewport(0, 0, kTile, kTile);
    glDisable(GL_SCISSOR_TEST);
    hairState();
    // Image pixels to the tile's clip space.
    const double s = t.scale;
    setHairUniforms(float(2.0 * s / kTile), float(-2.0 * s / kTile), float(-1.0 - 2.0 * t.ix), float(1.0 + 2.0 * t.iy));
}

std::size_t HairCanvas::runTileDraws(const std::vector<TileDraw>& draws, std::size_t from, std::size_t to) {
    HairBuffer* bound = nullptr;
    int pass = -1;
    float boost = -1;
    std::size_t hairs = 0;
    for (std::size_t i = from; i < to; ++i) {
        const TileDraw& d = draws[i];
        if (d.chunk != bound) (bound = d.chunk)->vao.bind();
        if (d.pass != pass) {
            hairProgram_->setUniformValue("alphaPass", pass = d.pass);
            glDepthMask(pass == 0 ? GL_TRUE : GL_FALSE);
        }
        if (d.boost != boost) hairProgram_->setUniformValue("widthBoost", boost = d.boost);
        glDrawElements(GL_TRIANGLE_STRIP, d.count, GL_UNSIGNED_INT, reinterpret_cast<void*>(std::size_t(d.first) * sizeof(GLuint)));
        hairs += d.hairs;
    }
    glDepthMask(GL_TRUE);
    hairProgram_->setUniformValue("alphaPass", 2);
    hairProgram_->setUniformValue("widthBoost", 1.0f);
    if (bound) bound->vao.release();
    return hairs;
}

void HairCanvas::runBudgeted(const std::vector<TileDraw>& draws, std::size_t& next, const QElapsedTimer& clock, double budgetMs) {
    // From `next` on, the draws that fit what is left of budgetMs since `clock` started, by the
    // time a hair took lately (at least one a call), each slice measured to its glFinish.
    while (next < draws.size()) {
        const double left = budgetMs - double(clock.nsecsElapsed()) * 1e-6;
        if (left <= 0) break;
        std::size_t to = next, hairs = 0;
        while (to < draws.size() && (to == next || double(hairs + draws[to].hairs) * hairMs_ <= left)) hairs += draws[to++].hairs;
        QElapsedTimer one;
        one.start();
        lastTileHairs_ += runTileDraws(draws, next, to);
        glFinish();  // the time is the rasterizer's (llvmpipe draws on the CPU, at the finish)
        if (hairs > 200) hairMs_ = 0.5 * hairMs_ + 0.5 * double(one.nsecsElapsed()) * 1e-6 / double(hairs);
        next = to;
    }
}

void HairCanvas::endTileDraws() {
    hairProgram_->release();
    glDisable(GL_PRIMITIVE_RESTART);
    glDisable(GL_DEPTH_TEST);
    glDisable(GL_BLEND);
}

void HairCanvas::drawRunInto(FurTile& t, HairBuffer& c, const Run& r) {
    // A committed stroke's run over a tile that is up to date: what a redraw of it would give.
    std::vector<TileDraw> draws;
    planRun(c, r, t.image(), t.scale, draws);
    if (draws.empty()) return;
    t.fbo->bind();
    beginTileDraws(t);
    lastTileHairs_ += runTileDraws(draws, 0, draws.size());
    endTileDraws();
    tileRenders_++;
}

void HairCanvas::dropTileJob() {
    job_.tile = nullptr;
    job_.draws.clear();
    job_.next = 0;
}

// A tile's framebuffer (RGBA8 and depth): an evicted tile's if one is spare.
std::unique_ptr<QOpenGLFramebufferObject> HairCanvas::newTileFbo() {
    if (!spareFbos_.empty()) {
        auto f = std::move(spareFbos_.back());
        spareFbos_.pop_back();
        return f;
    }
    QOpenGLFramebufferObjectFormat ff;
    ff.setAttachment(QOpenGLFramebufferObject::Depth);
    ff.setInternalTextureFormat(GL_RGBA8);
    return std::make_unique<QOpenGLFramebufferObject>(kTile, kTile, ff);
}

void HairCanvas::finishCommit(bool swap) {
    // Ends a committed stroke's drawing: its copies take their tiles' places (swap), or, cut
    // short (another change came first), the tiles are drawn again where the stroke is. The job
    // is over before its tiles are marked: markStale ends the commit of a tile it marks, and
    // finding its own targets still listed, this called itself without end (an undo right after
    // a stroke, while the stroke was still being drawn into the tiles, overflowed the stack).
    std::vector<CommitTarget> targets = std::move(commit_.targets);
    commit_.targets.clear();
    commit_.target = commit_.next = 0;
    commit_.holdLive = false;
    for (CommitTarget& ct : targets) {
        if (swap) std::swap(ct.tile->fbo, ct.fbo);
        else markStale(*ct.tile, commit_.bounds);
        if (ct.fbo && spareFbos_.size() < 4) spareFbos_.push_back(std::move(ct.fbo));
    }
}

bool HairCanvas::advanceCommit(Frame& f, double budgetMs) {
    // The committed stroke's draws over the tiles' copies, for what fits budgetMs; true when
    // it is done (and the copies shown).
    if (commit_.targets.empty()) return true;
    QElapsedTimer clock;
    clock.start();
    while (commit_.target < commit_.targets.size()) {
        CommitTarget& ct = commit_.targets[commit_.target];
        ct.fbo->bind();
        beginTileDraws(*ct.tile);
        runBudgeted(ct.draws, commit_.next, clock, budgetMs);
        endTileDraws();
        if (commit_.next < ct.draws.size()) return false;
        commit_.target++;
        commit_.next = 0;
        tileRenders_++;
    }
    f.changed = f.changed.united(commit_.bounds);
    f.tiles = true;
    finishCommit(true);
    return true;
}

int HairCanvas::renderTiles(Frame& f, double budgetMs) {
    // The visible tiles at the view's scale that are missing or out of date: missing ones first,
    // then those nearest the view's centre, for at most budgetMs. A tile is drawn into a
    // framebuffer of its own over as many frames as it takes (its draws planned at the start,
    // run for what fits the budget, by the time its hairs took lately); the tile shows what it
    // showed until its new picture is whole, then they swap.
    const double s = tileScale();
    if (s != lastTileScale_) {
        if (lastTileScale_ > 0) fallbackScale_ = lastTileScale_;
        lastTileScale_ = s;
    }
    const QRect vis = visibleTiles(s);
    if (vis.isNull() || vis.isEmpty()) return 0;
    std::vector<FurTile*> todo;
    for (int iy = vis.top(); iy <= vis.bottom(); ++iy)
        for (int ix = vis.left(); ix <= vis.right(); ++ix) {
            FurTile& t = tileAt(s, ix, iy);
            t.used = frameNo_;
            if (!t.drawn || t.stale) todo.push_back(&t);
        }
    // While the zoom changes frame to frame a tile begun would be of a scale gone by the next.
    const bool zooming = interacting_ && s != lastFrameScale_;
    lastFrameScale_ = s;
    if (uploading_ || todo.empty() || zooming) return int(todo.size());
    const QPointF centre = toImage(QPointF(width() / 2.0, height() / 2.0));
    std::stable_sort(todo.begin(), todo.end(), [&](const FurTile* a, const FurTile* b) {
        if ((a == job_.tile) != (b == job_.tile)) return a == job_.tile;  // the one begun first
        if (a->drawn != b->drawn) return !a->drawn;
        const QPointF da = a->image().center() - centre, db = b->image().center() - centre;
        return QPointF::dotProduct(da, da) < QPointF::dotProduct(db, db);
    });
    if (job_.tile && job_.tile != todo.front()) dropTileJob();  // it went out of view, or is done
    QElapsedTimer clock;
    clock.start();
    lastTileHairs_ = 0;
    std::size_t done = 0;
    for (FurTile* t : todo) {
        if (!job_.tile) {
            job_.tile = t;
            job_.draws.clear();
            job_.next = 0;
            // What to draw: the whole tile, or the area a change touched (the tile's picture
            // kept around it): hairs reaching into it, clipped to it, give there exactly what a
            // redraw of the whole tile would.
            const bool part = t->drawn && !t->dirty.isNull();
            job_.area = part ? t->dirty : t->image();
            job_.scissor = QRect();
            if (part) {
                const QRectF im = t->image();
                const double k = kTile / im.width();
                const int x0 = std::clamp(int(std::floor((job_.area.left() - im.left()) * k)), 0, kTile);
                const int x1 = std::clamp(int(std::ceil((job_.area.right() - im.left()) * k)), 0, kTile);
                const int y0 = std::clamp(int(std::floor((job_.area.top() - im.top()) * k)), 0, kTile);
                const int y1 = std::clamp(int(std::ceil((job_.area.bottom() - im.top()) * k)), 0, kTile);
                job_.scissor = QRect(x0, kTile - y1, x1 - x0, y1 - y0);  // GL rows, bottom up
                // The area in whole tile pixels, so the hairs chosen cover all it clears.
                job_.area = QRectF(im.left() + x0 / k, im.top() + y0 / k, (x1 - x0) / k, (y1 - y0) / k);
            }
            for (const auto& c : committed_)
                for (const Run& r : c->runs) planRun(*c, r, job_.area, s, job_.draws);
            if (!job_.fbo) job_.fbo = newTileFbo();
            if (part)
                QOpenGLFramebufferObject::blitFramebuffer(job_.fbo.get(), QRect(0, 0, kTile, kTile), t->fbo.get(), QRect(0, 0, kTile, kTile),
                                                          GL_COLOR_BUFFER_BIT | GL_DEPTH_BUFFER_BIT, GL_NEAREST);
            job_.fbo->bind();
            glDisable(GL_SCISSOR_TEST);
            if (part) {
                glEnable(GL_SCISSOR_TEST);
                glScissor(job_.scissor.x(), job_.scissor.y(), job_.scissor.width(), job_.scissor.height());
            }
            glClearColor(0, 0, 0, 0);
            glClear(GL_COLOR_BUFFER_BIT | GL_DEPTH_BUFFER_BIT);
            glDisable(GL_SCISSOR_TEST);
        }
        job_.fbo->bind();
        beginTileDraws(*t);
        if (!job_.scissor.isNull()) {
            glEnable(GL_SCISSOR_TEST);
            glScissor(job_.scissor.x(), job_.scissor.y(), job_.scissor.width(), job_.scissor.height());
        }
        runBudgeted(job_.draws, job_.next, clock, budgetMs);
        glDisable(GL_SCISSOR_TEST);
        endTileDraws();
        if (job_.next < job_.draws.size()) break;  // the budget is spent: on with it next frame
        // Whole: the new picture takes the tile's place.
        if (!t->drawn) f.newTiles = true;
        std::swap(t->fbo, job_.fbo);
        t->drawn = true;
        t->stale = false;
        t->dirty = QRectF();
        tileRedraws_++;
        tileRenders_++;
        f.changed = f.changed.united(job_.area);
        f.tiles = true;
        ++done;
        dropTileJob();
        if (double(clock.nsecsElapsed()) * 1e-6 >= budgetMs) break;
    }
    return int(todo.size() - done);
}

bool HairCanvas::onlyTilesLeft() const {
    // And no change waiting for its frame (new hairs, photo or live hairs): it comes first.
    return pendingTiles_ > 0 && !interacting_ && !session_->stroking() && !uploading_ && commit_.targets.empty() && !photoPending_ &&
           showFur_ && !renderTexture_ && photoTexture_ && glReady_ && !groomDirty_ && !photoDirty_ && !liveDirty_;
}

namespace {
// A step of tile drawing between frames: an event that arrives meanwhile (the press that begins
// a stroke) waits for it, and each step ends with a glFinish. 45 ms, a frame's share at rest: at
// 25 ms the window's longest wait fell by 5-9 ms but a redraw of every tile took 16 % longer
// (bench_preview 5 5: 16.5 s against 14.2 s).
constexpr double kTileStepMs = 45.0;
}  // namespace

void HairCanvas::applyFit() {
    const Image& photo = session_->photo();
    if (!fit_ || photo.empty()) return;
    const double s = std::min(double(width()) / photo.width(), double(height()) / photo.height());
    scale_ = s;
    origin_ = QPointF((width() - photo.width() * s) / 2.0, (height() - photo.height() * s) / 2.0);
}

void HairCanvas::workTiles() {
    applyFit();
    const bool moved = scale_ != lastViewScale_ || origin_ != lastViewOrigin_;  // not yet on screen: its tiles are others
    if (!onlyTilesLeft() || !isVisible() || moved) {
        update();  // something else to do, or the view moved: frames again
        return;
    }
    makeCurrent();
    Frame f;
    f.fbSize = size() * devicePixelRatioF();
    pendingTiles_ = renderTiles(f, kTileStepMs);
    doneCurrent();
    ++tileSteps_;
    if (f.tiles) {
        workChanged_ = workChanged_.united(f.changed);
        workNewTiles_ = workNewTiles_ || f.newTiles;
        update();
    } else if (pendingTiles_ > 0) {
        tileWork_.start();
    } else {
        update();
    }
}

void HairCanvas::drawTileQuad(GLuint texture, const QRectF& d, const QSize& fb) {
    // A tile's texture over device rectangle d (top-down pixels) of a framebuffer of size fb.
    const float x0 = float(2.0 * d.left() / fb.width() - 1.0), x1 = float(2.0 * d.right() / fb.width() - 1.0);
    const float y0 = float(1.0 - 2.0 * d.bottom() / fb.height()), y1 = float(1.0 - 2.0 * d.top() / fb.height());
    blitProgram_->setUniformValue("rect", x0, y0, x1, y1);
    glBindTexture(GL_TEXTURE_2D, texture);
    glDrawArrays(GL_TRIANGLES, 0, 6);
}

void HairCanvas::composeTiles(const Frame& f) {
    // The view's tiles over the photo; where one is not drawn yet, the tiles of the nearest other
    // scale that has some there, stretched (the missing tile's area scissored).
    const double s = tileScale();
    const QRect vis = visibleTiles(s);
    if (vis.isNull() || vis.isEmpty()) return;
    const QSize fb = f.fbSize;
    const double dpr = devicePixelRatioF();
    const QRect box = f.full ? QRect(QPoint(0, 0), fb)
                             : QRect(int(std::floor(f.box.x() * dpr)), int(std::floor(f.box.y() * dpr)), int(std::ceil(f.box.width() * dpr)),
                                     int(std::ceil(f.box.height() * dpr)));
    std::vector<double> others;  // scales with drawn tiles, nearest first (the last one shown first)
    for (const auto& t : tiles_)
        if (t->drawn && t->scale != s && std::find(others.begin(), others.end(), t->scale) == others.end()) others.push_back(t->scale);
    std::sort(others.begin(), others.end(), [&](double a, double b) {
        if ((a == fallbackScale_) != (b == fallbackScale_)) return a == fallbackScale_;
        return std::abs(std::log(a / s)) < std::abs(std::log(b / s));
    });
    glEnable(GL_BLEND);
    glBlendFunc(GL_ONE, GL_ONE_MINUS_SRC_ALPHA);
    blitProgram_->bind();
    blitProgram_->setUniformValue("fur", 0);
    glActiveTexture(GL_TEXTURE0);
    blitVao_.bind();
    bool reduced = false;
    for (int iy = vis.top(); iy <= vis.bottom(); ++iy)
        for (int ix = vis.left(); ix <= vis.right(); ++ix) {
            FurTile* t = nullptr;
            for (auto& u : tiles_)
                if (u->scale == s && u->ix == ix && u->iy == iy) t = u.get();
            if (t && t->drawn) {
                const QRectF d = tileOnScreen(*t);
                if (!d.intersects(box)) continue;
                glBindTexture(GL_TEXTURE_2D, t->fbo->texture());
                glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MIN_FILTER, GL_NEAREST);
                glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MAG_FILTER, GL_NEAREST);
                drawTileQuad(t->fbo->texture(), d, fb);
                continue;
            }
            reduced = true;
            FurTile probe;
            probe.scale = s;
            probe.ix = ix;
            probe.iy = iy;
            const QRectF im = probe.image();
            const QRect area = tileOnScreen(probe).toAlignedRect().intersected(box);
            if (area.isEmpty()) continue;
            for (double o : others) {
                bool any = false;
                for (auto& u : tiles_) {
                    if (u->scale != o || !u->drawn || !u->image().intersects(im)) continue;
                    if (!any) {
                        glEnable(GL_SCISSOR_TEST);
                        glScissor(area.x(), fb.height() - area.y() - area.height(), area.width(), area.height());
                    }
                    any = true;
                    glBindTexture(GL_TEXTURE_2D, u->fbo->texture());
                    glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MIN_FILTER, GL_LINEAR);
                    glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MAG_FILTER, GL_LINEAR);
                    drawTileQuad(u->fbo->texture(), tileOnScreen(*u), fb);
                }
                if (any) break;
            }
            // Back to the frame's own scissor.
            if (f.full) glDisable(GL_SCISSOR_TEST);
            else glScissor(box.x(), fb.height() - box.y() - box.height(), box.width(), box.height());
        }
    if (reduced) reducedFrames_++;
    blitProgram_->setUniformValue("rect", -1.0f, -1.0f, 1.0f, 1.0f);
    blitVao_.release();
    glBindTexture(GL_TEXTURE_2D, 0);
    blitProgram_->release();
    glDisable(GL_BLEND);
}

QRectF HairCanvas::append(HairBuffer& b, const Groom& g, std::size_t& count, int stride) {
    // Only the hairs added since the last upload: a stroke's cost per frame follows what is new.
    std::vector<HairVertex> verts;
    std::vector<GLuint> idx;
    build_hairs(g, count, g.size(), GLuint(b.vertices), verts, &idx, stride);
    const QRectF bounds = vertex_bounds(verts);
    if (b.vertices + verts.size() > b.vcap || std::size_t(b.indices) + idx.size() > b.icap) {
        // Grow the buffers (by half), keeping what they hold: copy on the GPU side.
        const std::size_t vcap = std::max<std::size_t>(3 * (b.vertices + verts.size()) / 2, 1 << 18);
        const std::size_t icap = std::max<std::size_t>(3 * (std::size_t(b.indices) + idx.size()) / 2, 9 << 15);
        QOpenGLBuffer nv(QOpenGLBuffer::VertexBuffer), ni(QOpenGLBuffer::IndexBuffer);
        nv.create();
        ni.create();
        bufferData(nv, GL_ARRAY_BUFFER, vcap * sizeof(HairVertex), nullptr);
        bufferData(ni, GL_ELEMENT_ARRAY_BUFFER, icap * sizeof(GLuint), nullptr);
        if (b.vertices > 0) {
            glBindBuffer(GL_COPY_READ_BUFFER, b.vbo.bufferId());
            glBindBuffer(GL_COPY_WRITE_BUFFER, nv.bufferId());
            glCopyBufferSubData(GL_COPY_READ_BUFFER, GL_COPY_WRITE_BUFFER, 0, 0, GLsizeiptr(b.vertices * sizeof(HairVertex)));
            glBindBuffer(GL_COPY_READ_BUFFER, b.ibo.bufferId());
            glBindBuffer(GL_COPY_WRITE_BUFFER, ni.bufferId());
            glCopyBufferSubData(GL_COPY_READ_BUFFER, GL_COPY_WRITE_BUFFER, 0, 0, GLsizeiptr(std::size_t(b.indices) * sizeof(GLuint)));
        }
        b.vbo.destroy();
        b.ibo.destroy();
        b.vbo = nv;
        b.ibo = ni;
        b.vcap = vcap;
        b.icap = icap;
        // The vertex array points at the new buffers.
        b.vao.bind();
        b.vbo.bind();
        b.ibo.bind();
        setHairAttributes();
        b.vao.release();
    }
    b.vao.bind();
    b.vbo.bind();
    glBufferSubData(GL_ARRAY_BUFFER, GLintptr(b.vertices * sizeof(HairVertex)), GLsizeiptr(verts.size() * sizeof(HairVertex)), verts.data());
    b.ibo.bind();
    glBufferSubData(GL_ELEMENT_ARRAY_BUFFER, GLintptr(std::size_t(b.indices) * sizeof(GLuint)), GLsizeiptr(idx.size() * sizeof(GLuint)),
                    idx.data());
    b.vao.release();
    b.vertices += verts.size();
    b.indices += int(idx.size());
    count = g.size();
    return bounds;
}

void HairCanvas::setHairUniforms(float sx, float sy, float ox, float oy) {
    hairProgram_->bind();
    hairProgram_->setUniformValue("scale", sx, sy);
    hairProgram_->setUniformValue("offset", ox, oy);
    hairProgram_->setUniformValue("pxPerImage", float(scale_));
    hairProgram_->setUniformValue("zTop", zTop_);
    // The brightest lights of the document's rig (at most 8) and its ambient.
    std::vector<Light> lights = session_->lights().lights;
    std::sort(lights.begin(), lights.end(), [](const Light& a, const Light& b) {
        return a.colour.r + a.colour.g + a.colour.b > b.colour.r + b.colour.g + b.colour.b;
    });
    if (lights.size() > 8) lights.resize(8);
    QVector3D dirs[8], cols[8];
    for (std::size_t i = 0; i < lights.size(); ++i) {
        dirs[i] = {lights[i].direction.x, lights[i].direction.y, lights[i].direction.z};
        cols[i] = {lights[i].colour.r, lights[i].colour.g, lights[i].colour.b};
    }
    hairProgram_->setUniformValue("nLights", int(lights.size()));
    if (!lights.empty()) {
        hairProgram_->setUniformValueArray("lightDir", dirs, int(lights.size()));
        hairProgram_->setUniformValueArray("lightColour", cols, int(lights.size()));
    }
    const Rgb& a = session_->lights().ambient;
    hairProgram_->setUniformValue("ambient", QVector3D(a.r, a.g, a.b));
    const Document& doc = session_->document();
    hairProgram_->setUniformValue("ambientScale", doc.render.scattering == Scattering::Single ? 1.0f : kPreviewDualAmbient);
    hairProgram_->setUniformValue("widthBoost", 1.0f);
    hairProgram_->setUniformValue("alphaPass", 2);  // the moving view's stand-in: one pass
    // Each layer's shading (the first 16; later layers look like the 16th).
    QVector4D kk[kShadedLayers];
    QVector3D spec[kShadedLayers];
    GLint holdout[kShadedLayers];
    for (int l = 0; l < kShadedLayers; ++l) {
        const std::size_t i = std::min(std::size_t(l), doc.layers.empty() ? 0 : doc.layers.size() - 1);
        const ShadingParams sp = i < doc.layers.size() ? doc.layers[i].shading : ShadingParams{};
        kk[l] = {sp.diffuse, sp.specular, sp.exponent, sp.secondary};
        spec[l] = {sp.specular_colour.r, sp.specular_colour.g, sp.specular_colour.b};
        holdout[l] = i < holdoutSlice_.size() ? holdoutSlice_[i] : -1;
    }
    hairProgram_->setUniformValueArray("layerKK", kk, kShadedLayers);
    hairProgram_->setUniformValueArray("layerGain", layerGain_.data(), kShadedLayers);
    hairProgram_->setUniformValueArray("layerSpec", spec, kShadedLayers);
    hairProgram_->setUniformValueArray("layerHoldout", holdout, kShadedLayers);
    const Image& photo = session_->photo();
    hairProgram_->setUniformValue("imageSize", float(photo.width()), float(photo.height()));
    hairProgram_->setUniformValue("holdouts", 1);
    glActiveTexture(GL_TEXTURE1);
    glBindTexture(GL_TEXTURE_2D_ARRAY, holdoutTexture_);
    glActiveTexture(GL_TEXTURE0);
}

void HairCanvas::drawLive(int from) {
    // Dense fur under the brush: every k-th hair of the stroke, a little wider, stands in while it
    // is drawn (see previewStride); all of them are drawn once it is committed. In the two passes
    // of the committed fur, so the stroke looks the same before and after the release.
    if (liveStride_ > 1) hairProgram_->setUniformValue("widthBoost", std::min(1.5f, std::sqrt(float(liveStride_))));
    drawHairs(live_, from);
    hairProgram_->setUniformValue("widthBoost", 1.0f);
}

int HairCanvas::previewStride(const Groom& g) const {
    // Fragments per screen pixel of the stroke's first hairs: hairs per image pixel of their
    // roots' extent (a disc in its bounding square) times their mean length, over the zoom. Past
    // 24 layers of hair another layer hardly changes a pixel, and under a software rasterizer the
    // fragments are the cost; the stride keeps the preview near that, counting each of the two
    // passes the live layer is drawn in (drawLive) as a layer: 12 hairs deep.
    if (g.size() < 2000 || scale_ <= 0) return 1;
    float x0 = 1e30f, y0 = 1e30f, x1 = -1e30f, y1 = -1e30f;
    double len = 0;
    const std::size_t step = std::max<std::size_t>(1, g.size() / 256);
    std::size_t sampled = 0;
    for (std::size_t h = 0; h < g.size(); ++h) {
        const P3 r = g.root(h);
        x0 = std::min(x0, r.x);
        x1 = std::max(x1, r.x);
        y0 = std::min(y0, r.y);
        y1 = std::max(y1, r.y);
        if (h % step == 0) {
            len += double(g.length(h));
            ++sampled;
        }
    }
    const double area = 0.785 * double(std::max(1.0f, x1 - x0)) * double(std::max(1.0f, y1 - y0));
    const double overdraw = double(g.size()) / area * (len / double(sampled)) / scale_;
    return std::clamp(int(overdraw / 12.0), 1, 16);
}

void HairCanvas::drawHairs(HairBuffer& b, int from) {
    if (b.indices <= from) return;
    b.vao.bind();
    // Two passes: the hairs' opaque parts write depth, so hair in front hides hair behind; then
    // their faint parts (thin tips, hairs under half a screen pixel) are blended without writing
    // it, as the renderer's rays pass a hair with the probability of its transparency: a faint
    // tip in front must not hide the dense fur behind it.
    const void* offset = reinterpret_cast<void*>(std::size_t(from) * sizeof(GLuint));
    hairProgram_->setUniformValue("alphaPass", 0);
    glDrawElements(GL_TRIANGLE_STRIP, b.indices - from, GL_UNSIGNED_INT, offset);
    hairProgram_->setUniformValue("alphaPass", 1);
    glDepthMask(GL_FALSE);
    glDrawElements(GL_TRIANGLE_STRIP, b.indices - from, GL_UNSIGNED_INT, offset);
    glDepthMask(GL_TRUE);
    hairProgram_->setUniformValue("alphaPass", 2);
    b.vao.release();
}

// Sync, part 1: the photo, holdout, overlay and render textures, for what changed since the last
// frame. True when the whole frame must be drawn again.
bool HairCanvas::syncTextures() {
    bool full = false;
    if (photoDirty_) uploadPhoto();
    if (photoPending_ && continuePhotoUpload(kPhotoUploadBytes)) full = true;  // the photo came in: draw it all
    if (session_->growth().get() != holdoutGrowth_) {
        uploadHoldouts();
        full = true;
    }
    if (overlayDirty_) {
        buildOverlay();
        overlayTexture_.reset();
        if (!overlay_.isNull()) {
            overlayTexture_ = std::make_unique<QOpenGLTexture>(overlay_, QOpenGLTexture::DontGenerateMipMaps);
            overlayTexture_->setMinificationFilter(QOpenGLTexture::Linear);
            overlayTexture_->setMagnificationFilter(QOpenGLTexture::Nearest);
            overlayTexture_->setWrapMode(QOpenGLTexture::ClampToEdge);
        }
    }
    if (renderDirty_) {
        renderDirty_ = false;
        renderTexture_.reset();
        if (!render_.isNull()) {
            renderTexture_ = std::make_unique<QOpenGLTexture>(render_, QOpenGLTexture::GenerateMipMaps);
            renderTexture_->setMinificationFilter(QOpenGLTexture::LinearMipMapLinear);
            renderTexture_->setMagnificationFilter(QOpenGLTexture::Linear);
            renderTexture_->setWrapMode(QOpenGLTexture::ClampToEdge);
        }
    }
    return full;
}

// Sync, part 2: the committed and live hairs' buffers. What they changed goes into `f`: the image
// area with new hairs, a cleared live layer, or a whole redraw. A committed stroke is drawn into
// the tiles it touches at once; everything else marks tiles out of date, for renderTiles.
void HairCanvas::syncHairs(Frame& f, QElapsedTimer& clock) {
    const Groom& groom = session_->groom();
    if (groomDirty_) {
        groomDirty_ = false;
        const bool same = session_->groomSerial() == committedSerial_ && !uploading_;
        if (uploading_ && session_->groomSerial() == committedSerial_ && groom.size() >= drawnHairs_) {
            // Hairs added or removed past those uploaded so far (a stroke, or its undo, while a
            // whole groom comes in): the upload goes on from there to the groom's new end, in
            // the chunks a fresh upload would make, with the gains of the groom as it is now.
            updateLayerGains(groom);
            startUploadWorker(groom);
        } else if (same && groom.size() > drawnHairs_ && !committed_.empty()) {
            // A stroke committed: its hairs appended at the end of the groom, a run of their own,
            // drawn over the tiles they reach; which is what a redraw of those tiles gives (runs
            // are drawn in order).
            appendCommitted(groom, groom.size(), true);
            HairBuffer& c = *committed_.back();
            const Run& r = c.runs.back();
            // The colour gains follow a groom that has grown by a quarter (the first strokes):
            // the fur already drawn is drawn again with them.
            if (double(groom.size()) > 1.25 * double(gainHairs_) && updateLayerGains(groom)) {
                markStale({});
            } else {
                // The stroke's run is drawn over copies of the visible tiles it reaches, over as
                // many frames as it takes (advanceCommit); the live layer keeps showing the
                // stroke until the copies take the tiles' places, all in one frame. Tiles out
                // of view, of another scale or out of date are drawn again later.
                finishCommit(false);
                const double s = tileScale();
                if (job_.tile) planRun(c, r, job_.area, job_.tile->scale, job_.draws);  // a tile being drawn has it last
                const QRect vis = visibleTiles(s);
                for (auto& t : tiles_) {
                    if (!t->image().intersects(r.bounds) || t.get() == job_.tile) continue;
                    const bool shown = t->scale == s && vis.contains(t->ix, t->iy);
                    if (!shown || !t->drawn || t->stale) {
                        markStale(*t, r.bounds);
                        continue;
                    }
                    CommitTarget ct;
                    ct.tile = t.get();
                    planRun(c, r, t->image(), s, ct.draws);
                    if (ct.draws.empty()) continue;
                    ct.fbo = newTileFbo();
                    QOpenGLFramebufferObject::blitFramebuffer(ct.fbo.get(), QRect(0, 0, kTile, kTile), t->fbo.get(), QRect(0, 0, kTile, kTile),
                                                              GL_COLOR_BUFFER_BIT | GL_DEPTH_BUFFER_BIT, GL_NEAREST);
                    commit_.targets.push_back(std::move(ct));
                }
                commit_.bounds = r.bounds;
                commit_.holdLive = !commit_.targets.empty() && liveShown_;
            }
        } else if (same && groom.size() == drawnHairs_ && !committed_.empty()) {
            // The same hairs (a selection or a layer's look changed): drawn again as they are.
            markStale({});
        } else if (same && !committed_.empty()) {
            // The last hairs removed (a stroke undone): the buffers keep the rest; the tiles where
            // the removed ones were are drawn again.
            markStale(truncateCommitted(groom));
        } else {
            // The depth range the hairs' z maps into: once per change of the hairs (and so of the
            // depth they grow on), not per frame.
            const Image& depth = session_->depth();
            float top = 1.0f;
            for (std::size_t i = 0; i < depth.pixel_count(); i += 97) top = std::max(top, depth.data()[i]);
            zTop_ = top + 40.0f;  // hair stands above the surface
            updateLayerGains(groom);
            uploadCommitted(groom);
            if (!uploading_) markStale({});
        }
        committedSerial_ = session_->groomSerial();
    }
    if (uploading_) {
        // A slice of the upload per frame, so the window stays responsive with millions of hairs.
        const double spent = double(clock.nsecsElapsed()) * 1e-6;
        continueUpload(groom, std::max(4.0, (interacting_ ? 12.0 : 30.0) - spent));
    }
    if (liveDirty_) {
        liveDirty_ = false;
        const Groom& live = session_->liveHairs();
        if (session_->liveSerial() == liveSerial_ && live.size() >= drawnLive_) {
            if (drawnLive_ == 0) liveStride_ = previewStride(live);
            const QRectF r = append(live_, live, drawnLive_, liveStride_);  // only the new hairs are drawn
            f.changed = f.changed.united(r);
            liveBounds_ = liveBounds_.united(r);
        } else {
            // A new stroke, or the set replaced (the whole stroke grown once more at its release,
            // or none after it is committed): the live buffers are kept (no reallocation), refilled.
            live_.vertices = 0;
            live_.indices = 0;
            drawnLive_ = 0;
            liveStride_ = previewStride(live);
            f.changed = f.changed.united(liveBounds_);  // where the old live hairs were
            liveBounds_ = append(live_, live, drawnLive_, liveStride_);
            f.changed = f.changed.united(liveBounds_);
            f.liveReset = true;
        }
        liveSerial_ = session_->liveSerial();
        // A first stroke on a layer has no committed hairs to take the colour gains from: a layer
        // whose gain was never set takes it from the stroke as it grows, each time the stroke has
        // doubled (300, 600, ... hairs) up to the 20 000 the estimate samples: a few redraws, early
        // while they are cheap; the commit brings the gains up to date as before.
        if (live.size() == 0) {
            liveGainAt_ = kFirstLiveGain;  // the next stroke starts again
            liveGainLayer_ = -1;
        } else if (live.size() >= liveGainAt_ && liveGainAt_ <= kLastLiveGain) {
            liveGainAt_ = 2 * live.size();
            const int layer = live.layer[0];
            if (liveGainLayer_ < 0 && layer < kShadedLayers && layerGain_[std::size_t(layer)] == QVector3D(1, 1, 1)) liveGainLayer_ = layer;
            if (liveGainLayer_ >= 0 && updateLayerGains(session_->groom(), &live)) {
                markStale({});
                f.liveReset = true;
                f.full = true;
            }
        }
    }
}

void HairCanvas::paintGL() {
    QElapsedTimer timer;
    timer.start();
    ++frameNo_;
    const Image& photo = session_->photo();
    applyFit();
    // Whether this frame must redraw everything; else only what changed is redrawn (new hairs of
    // the stroke being drawn, a committed stroke's hairs, tiles drawn, the brush outline's old and
    // new places) and the rest of the framebuffer is kept from the last frame (PartialUpdate).
    Frame f;
    f.fbSize = size() * devicePixelRatioF();
    // All that is left is the upload's worker: the next frame is asked for when it has a chunk
    // (uploadPoll_), not at once (a frame that does nothing still costs Qt's composition).
    const auto onlyWorker = [this] { return waitingForWorker() && commit_.targets.empty() && !photoPending_; };
    const bool viewChanged = scale_ != lastViewScale_ || origin_ != lastViewOrigin_ || f.fbSize != lastFb_;
    f.viewChanged = viewChanged;
    const bool replaces = session_->liveReplacesGroom();
    f.full = fullNext_ || photoDirty_ || overlayDirty_ || renderDirty_ || showFur_ != lastShowFur_ || viewChanged || replaces ||
             holdScreenFur_ || !mattePoints_.empty();
    target_ = defaultFramebufferObject();
    // An edit that replaces fur on screen: the picture as it stands (nothing of the change synced
    // yet) is kept, and shown until the new one is whole. Painting or moving the view lets go.
    const bool mayHold = showFur_ && !renderTexture_ && photoTexture_ && !photo.empty() && !photoDirty_ && !photoPending_ &&
                         !viewChanged && f.fbSize == lastFb_ && showFur_ == lastShowFur_ && !session_->stroking() && !replaces &&
                         session_->liveHairs().size() == 0;
    if (holding_ && !mayHold) {
        holding_ = false;
        f.full = true;
    } else if (!holding_ && mayHold && replacingFur()) {
        if (!held_ || held_->size() != f.fbSize) {
            QOpenGLFramebufferObjectFormat ff;
            ff.setInternalTextureFormat(GL_RGBA8);
            held_ = std::make_unique<QOpenGLFramebufferObject>(f.fbSize, ff);
        }
        Frame old = f;
        old.full = true;
        old.box = rect();
        target_ = held_->handle();
        drawPicture(old);
        target_ = defaultFramebufferObject();
        holding_ = true;
    }
    if (holding_) f.full = true;
    if (syncTextures()) f.full = true;
    syncHairs(f, timer);
    const double tSync = double(timer.nsecsElapsed()) * 1e-6;
    // The tiles: this frame's share of the drawing (a smaller one while the view moves).
    if (showFur_ && !renderTexture_ && photoTexture_ && !photo.empty()) {
        double spent = double(timer.nsecsElapsed()) * 1e-6;
        // At rest most of a frame; while the view moves or a stroke is drawn, a small share.
        const double share = interacting_ || session_->stroking() ? 10.0 : 45.0;
        if (!commit_.targets.empty() && (f.viewChanged || session_->liveHairs().size() > 0)) finishCommit(false);  // overtaken
        const bool committed = advanceCommit(f, std::max(2.0, share - spent));
        spent = double(timer.nsecsElapsed()) * 1e-6;
        // Tiles finished between frames (workTiles) show in this one, which draws none itself
        // (the work goes on after it, between frames: the window's events come first).
        const bool shows = !workChanged_.isNull();
        if (shows) {
            f.changed = f.changed.united(workChanged_);
            f.tiles = true;
        }
        f.newTiles = std::exchange(workNewTiles_, false);
        workChanged_ = QRectF();
        pendingTiles_ = committed ? renderTiles(f, shows ? 0.0 : std::max(2.0, share - spent)) : 1;
        if (f.newTiles && live_.indices > 0 && !replaces) f.liveReset = true;  // its depth test against them
    } else {
        pendingTiles_ = 0;
    }
    const double tTiles = double(timer.nsecsElapsed()) * 1e-6;
    if (holding_ && newPictureWhole()) holding_ = false;  // this frame shows the new picture, whole
    if (holdScreenFur_ && (!replaces && (settled() || scale_ != heldScale_ || origin_ != heldOrigin_))) {
        holdScreenFur_ = false;
        f.full = true;
    }
    // The brush outline drawn by this frame (widget pixels; empty: none).
    f.tool = canvas_tool_info(tool_);
    f.ring = session_->hasDocument() && f.tool.gesture != CanvasToolInfo::Gesture::Click && !eyedropper_ && (rect().contains(cursor_.toPoint()) || !mattePoints_.empty());
    const double ringR = session_->brushRadius() * scale_ + 3.0;
    const QRectF ringRect = f.ring ? QRectF(cursor_ - QPointF(ringR, ringR), QSizeF(2 * ringR, 2 * ringR)) : QRectF();
    f.box = rect();  // what this frame redraws
    if (!f.full) {
        QRectF dirty = ringRect.united(lastRing_);
        if (!f.changed.isNull()) dirty = dirty.united(QRectF(toWidget(f.changed.topLeft()), toWidget(f.changed.bottomRight())).adjusted(-3, -3, 3, 3));
        f.box = dirty.toAlignedRect().intersected(rect());
        if (f.box.isEmpty() && !f.liveReset) {  // nothing changed: the kept frame is current
            if (onlyTilesLeft()) tileWork_.start();
            else if (!settled() && !onlyWorker()) QTimer::singleShot(0, this, qOverload<>(&QWidget::update));
            emit frameDrawn();
            return;
        }
        const double dpr = devicePixelRatioF();
        glEnable(GL_SCISSOR_TEST);
        glScissor(int(std::floor(f.box.x() * dpr)), int(std::floor((height() - f.box.y() - f.box.height()) * dpr)),
                  int(std::ceil(f.box.width() * dpr)), int(std::ceil(f.box.height() * dpr)));
        partialFrames_++;
    }
    fullNext_ = false;
    lastShowFur_ = showFur_;
    lastRing_ = ringRect;
    lastViewScale_ = scale_;
    lastViewOrigin_ = origin_;
    lastFb_ = f.fbSize;
    if (holding_) {
        ++heldFrames_;
        glBindFramebuffer(GL_FRAMEBUFFER, defaultFramebufferObject());
        glViewport(0, 0, f.fbSize.width(), f.fbSize.height());
        blitLayer(held_->texture(), true);  // the picture as it was
    } else {
        drawPicture(f);
    }
    glDisable(GL_SCISSOR_TEST);
    static const bool trace = qEnvironmentVariableIsSet("PELT_CANVAS_TRACE");
    if (trace) {
        glFinish();
        qInfo("frame %llu: sync %.1f ms, tiles %.1f ms (%s, %d pending, %zu hairs), all %.1f ms, full %d", (unsigned long long)frameNo_, tSync, tTiles - tSync,
              f.tiles ? "drew" : "none", pendingTiles_, lastTileHairs_, double(timer.nsecsElapsed()) * 1e-6, int(f.full));
    }
    drawDecorations(f);
    // More to draw: another frame once the events queued meanwhile are handled.
    // More to do: the next frame at once, or, while only the photo's levels are being built on
    // the worker, in a few milliseconds (no frames spinning on the UI thread meanwhile).
    if (onlyTilesLeft()) tileWork_.start();
    else if (!settled() && !onlyWorker())
        QTimer::singleShot(photoPending_ && photoPyramid_.empty() && pendingTiles_ == 0 ? 15 : 0, this, qOverload<>(&QWidget::update));
    emit frameDrawn();
}

void HairCanvas::drawPicture(const Frame& frame) {
    const Image& photo = session_->photo();
    glBindFramebuffer(GL_FRAMEBUFFER, target_);
    glViewport(0, 0, frame.fbSize.width(), frame.fbSize.height());
    glClearColor(0.145f, 0.145f, 0.15f, 1.0f);
    glClear(GL_COLOR_BUFFER_BIT | GL_DEPTH_BUFFER_BIT);
    if (!photoTexture_ || photo.empty()) return;
    Frame f = frame;
    f.sx = float(2.0 * scale_ / width());
    f.sy = float(-2.0 * scale_ / height());
    f.ox = float(2.0 * origin_.x() / width() - 1.0);
    f.oy = float(1.0 - 2.0 * origin_.y() / height());
    drawPhoto(f);
    if (showFur_ && !renderTexture_) drawFur(f);
    if (overlayTexture_) drawOverlay(f);
}

bool HairCanvas::replacingFur() const {
    // The document changed and its hairs are being grown again (a holdout, a matte, a layer's
    // look or list, the depth, the lights), or they came in and replace the hairs drawn; a
    // stroke's hairs appended at the end are drawn over the tiles in one step already.
    if (session_->rebuilding()) return true;
    if (session_->growth().get() != holdoutGrowth_ && holdoutGrowth_) return true;
    if (!groomDirty_) return false;
    const bool appended = session_->groomSerial() == committedSerial_ && !uploading_ && session_->groom().size() > drawnHairs_;
    return !appended && drawnHairs_ > 0;
}

bool HairCanvas::newPictureWhole() const {
    return !session_->rebuilding() && !groomDirty_ && !overlayDirty_ && session_->growth().get() == holdoutGrowth_ && settled();
}

// The photo (or the finished render, which replaces the preview) filling the view.
void HairCanvas::drawPhoto(const Frame& f) {
    const Image& photo = session_->photo();
    const float sx = f.sx, sy = f.sy, ox = f.ox, oy = f.oy;
    glDisable(GL_DEPTH_TEST);
    glDisable(GL_BLEND);
    photoProgram_->bind();
    photoProgram_->setUniformValue("scale", sx, sy);
    photoProgram_->setUniformValue("offset", ox, oy);
    photoProgram_->setUniformValue("size", float(photo.width()), float(photo.height()));
    photoProgram_->setUniformValue("photo", 0);
    // The finished render replaces the preview (the photo alone still shows with B).
    glActiveTexture(GL_TEXTURE0);
    if (showFur_ && renderTexture_) renderTexture_->bind();
    else glBindTexture(GL_TEXTURE_2D, photoTexture_);
    photoVao_.bind();
    glDrawArrays(GL_TRIANGLES, 0, 6);
    photoVao_.release();
    glBindTexture(GL_TEXTURE_2D, 0);
    photoProgram_->release();

}

// The screen-sized layer of a comb or erase stroke: the whole groom as the stroke makes it,
// drawn each frame; it stays on screen after the release until the tiles have the new groom.
void HairCanvas::drawScreenFur(const Frame& f) {
    const QSize fbSize = f.fbSize;
    const bool replaces = session_->liveReplacesGroom();
    if (replaces) {
        fur_->bind();
        glViewport(0, 0, fbSize.width(), fbSize.height());
        glDisable(GL_SCISSOR_TEST);
        glClearColor(0, 0, 0, 0);
        glClear(GL_COLOR_BUFFER_BIT | GL_DEPTH_BUFFER_BIT);
        hairState();
        setHairUniforms(f.sx, f.sy, f.ox, f.oy);
        if (live_.indices > 0) drawLive();
        hairProgram_->release();
        glDisable(GL_PRIMITIVE_RESTART);
        glDisable(GL_DEPTH_TEST);
        holdScreenFur_ = true;
        heldScale_ = scale_;
        heldOrigin_ = origin_;
    }
    glBindFramebuffer(GL_FRAMEBUFFER, target_);
    glViewport(0, 0, fbSize.width(), fbSize.height());
    blitLayer(fur_->texture());
}

// A screen-sized layer (premultiplied) over the frame.
void HairCanvas::blitLayer(GLuint texture, bool replace) {
    if (replace) glDisable(GL_BLEND);
    else glEnable(GL_BLEND);
    glBlendFunc(GL_ONE, GL_ONE_MINUS_SRC_ALPHA);
    blitProgram_->bind();
    blitProgram_->setUniformValue("fur", 0);
    blitProgram_->setUniformValue("rect", -1.0f, -1.0f, 1.0f, 1.0f);
    glActiveTexture(GL_TEXTURE0);
    blitVao_.bind();
    glBindTexture(GL_TEXTURE_2D, texture);
    glDrawArrays(GL_TRIANGLES, 0, 6);
    blitVao_.release();
    glBindTexture(GL_TEXTURE_2D, 0);
    blitProgram_->release();
    glDisable(GL_BLEND);
}

// The fur passes: the committed fur's tiles and the live layer (the stroke being drawn), brought
// up to date, then laid over the photo.
void HairCanvas::drawFur(const Frame& f) {
    const float sx = f.sx, sy = f.sy, ox = f.ox, oy = f.oy;
    const QSize fbSize = f.fbSize;
    // The committed fur is in tiles (renderTiles); the live layer, the widget's size, is the
    // stroke being drawn (its new hairs drawn into it as they come, depth-tested against the
    // committed fur's tiles). A frame is the photo, the tiles and the live layer. A comb or
    // erase stroke changes hairs already there: the committed fur then shows the groom as the
    // stroke makes it, redrawn each frame (drawScreenFur).
    if (!fur_ || fur_->size() != fbSize) {
        QOpenGLFramebufferObjectFormat ff;
        ff.setAttachment(QOpenGLFramebufferObject::Depth);
        ff.setInternalTextureFormat(GL_RGBA8);
        fur_ = std::make_unique<QOpenGLFramebufferObject>(fbSize, ff);
        liveFur_ = std::make_unique<QOpenGLFramebufferObject>(fbSize, ff);
        holdScreenFur_ = false;
    }
    const bool replaces = session_->liveReplacesGroom();
    if (replaces || holdScreenFur_) drawScreenFur(f);
    else composeTiles(f);
    const bool liveLayer = !replaces && (live_.indices > 0 || commit_.holdLive);
    liveShown_ = liveLayer;
    if (!replaces && (f.liveReset || f.viewChanged || live_.indices > liveCached_) && live_.indices > 0) {
        const bool liveAll = f.liveReset || f.viewChanged;
        liveFur_->bind();
        glViewport(0, 0, fbSize.width(), fbSize.height());
        if (liveAll) {
            // Cleared, with the committed fur's depth (its tiles') so that hairs in front hide the new ones.
            glDisable(GL_SCISSOR_TEST);
            glClearColor(0, 0, 0, 0);
            glClearDepth(1.0);
            glClear(GL_COLOR_BUFFER_BIT | GL_DEPTH_BUFFER_BIT);
            const double s = tileScale();
            for (auto& t : tiles_) {
                if (t->scale != s || !t->drawn) continue;
                const QRect d = tileOnScreen(*t).toRect();
                if (!d.intersects(QRect(QPoint(0, 0), fbSize))) continue;
                QOpenGLFramebufferObject::blitFramebuffer(liveFur_.get(), QRect(d.x(), fbSize.height() - d.y() - kTile, kTile, kTile), t->fbo.get(),
                                                          QRect(0, 0, kTile, kTile), GL_DEPTH_BUFFER_BIT, GL_NEAREST);
            }
            if (!f.full) glEnable(GL_SCISSOR_TEST);
            liveFur_->bind();
        }
        hairState();
        setHairUniforms(sx, sy, ox, oy);
        drawLive(liveAll ? 0 : liveCached_);
        hairProgram_->release();
        glDisable(GL_PRIMITIVE_RESTART);
        glDisable(GL_DEPTH_TEST);
    }
    liveCached_ = live_.indices;
    glBindFramebuffer(GL_FRAMEBUFFER, target_);
    glViewport(0, 0, fbSize.width(), fbSize.height());
    if (liveLayer) blitLayer(liveFur_->texture());
}

// The tool's overlay (a matte's tint, a map's shades) over photo and fur.
void HairCanvas::drawOverlay(const Frame& f) {
    const Image& photo = session_->photo();
    glEnable(GL_BLEND);
    glBlendFunc(GL_SRC_ALPHA, GL_ONE_MINUS_SRC_ALPHA);
    photoProgram_->bind();
    photoProgram_->setUniformValue("scale", f.sx, f.sy);
    photoProgram_->setUniformValue("offset", f.ox, f.oy);
    photoProgram_->setUniformValue("size", float(photo.width()), float(photo.height()));
    photoProgram_->setUniformValue("photo", 0);
    glActiveTexture(GL_TEXTURE0);
    overlayTexture_->bind();
    photoVao_.bind();
    glDrawArrays(GL_TRIANGLES, 0, 6);
    photoVao_.release();
    overlayTexture_->release();
    photoProgram_->release();
    glDisable(GL_BLEND);
}

// Decorations, drawn with QPainter over the GL frame: the selected stroke's path and band, the
// brush outline (and the matte stroke or box being drawn).
void HairCanvas::drawDecorations(const Frame& f) {
    const QRect& box = f.box;
    // The selected stroke: its path and the band its brush covered.
    const Stroke* selected = session_->selectedStrokeData();
    if (selected && !selected->points.empty()) {
        QPainter p(this);
        p.setClipRect(box);  // a partial frame keeps the rest, with the band already drawn there
        p.setRenderHint(QPainter::Antialiasing);
        QPainterPath path(toWidget(QPointF(selected->points.front().x, selected->points.front().y)));
        for (const StrokePoint& q : selected->points) path.lineTo(toWidget(QPointF(q.x, q.y)));
        if (selected->points.size() == 1) path.lineTo(path.currentPosition() + QPointF(0.01, 0));
        p.setPen(QPen(QColor(90, 200, 255, 34), 2.0 * selected->radius * scale_, Qt::SolidLine, Qt::RoundCap, Qt::RoundJoin));
        p.drawPath(path);
        p.setPen(QPen(QColor(0, 0, 0, 170), 3.0, Qt::SolidLine, Qt::RoundCap, Qt::RoundJoin));
        p.drawPath(path);
        p.setPen(QPen(QColor(120, 220, 255, 255), 1.5, Qt::DashLine, Qt::RoundCap, Qt::RoundJoin));
        p.drawPath(path);
    }

    // The brush outline, over everything (and the matte stroke being drawn).
    if (f.ring) {
        QPainter p(this);
        p.setClipRect(box);
        p.setRenderHint(QPainter::Antialiasing);
        if (f.tool.gesture == CanvasToolInfo::Gesture::Box && mattePoints_.size() > 1) {
            p.setPen(QPen(QColor(255, 220, 80), 1.5, Qt::DashLine));
            p.setBrush(Qt::NoBrush);
            p.drawRect(QRectF(toWidget(mattePoints_.front()), toWidget(mattePoints_.back())).normalized());
        } else if (mattePoints_.size() > 1) {
            QPainterPath path(toWidget(mattePoints_.front()));
            for (const QPointF& q : mattePoints_) path.lineTo(toWidget(q));
            p.setPen(QPen(f.tool.trail, 2.0 * session_->brushRadius() * scale_, Qt::SolidLine, Qt::RoundCap, Qt::RoundJoin));
            p.drawPath(path);
        }
        const double r = session_->brushRadius() * scale_;
        p.setPen(QPen(QColor(0, 0, 0, 160), 3.0));
        p.drawEllipse(cursor_, r, r);
        p.setPen(QPen(QColor(255, 255, 255, 220), 1.2));
        p.drawEllipse(cursor_, r, r);
    }
}

double HairCanvas::drawFrameNow() {
    QElapsedTimer t;
    t.start();
    fullNext_ = true;
    makeCurrent();
    paintGL();
    glFinish();
    doneCurrent();
    return double(t.nsecsElapsed()) * 1e-6;
}

std::size_t HairCanvas::memoryBytes() const {
    std::size_t bytes = live_.vcap * sizeof(HairVertex) + live_.icap * sizeof(GLuint);
    for (const auto& c : committed_) bytes += c->vcap * sizeof(HairVertex) + c->icap * sizeof(GLuint);
    std::size_t fbos = spareFbos_.size() + (job_.fbo ? 1 : 0) + commit_.targets.size();
    for (const auto& t : tiles_) fbos += t->fbo ? 1 : 0;
    if (upload_) {  // chunks the upload's worker built, waiting for a frame to upload them
        std::lock_guard lock(upload_->m);
        for (const UploadWork::Chunk& c : upload_->ready) bytes += c.verts.capacity() * sizeof(HairVertex) + c.idx.capacity() * sizeof(GLuint);
    }
    return bytes + fbos * std::size_t(kTile) * kTile * 8;  // RGBA8 and a 32-bit depth
}

QImage HairCanvas::grabSettled() {
    // Each grab draws a frame (paintGL): the tiles' share of it, and the upload's.
    QImage image = grabFramebuffer();
    for (int i = 0; i < 100000 && !settled(); ++i) image = grabFramebuffer();
    return image;
}

QPointF HairCanvas::toImage(QPointF w) const { return (w - origin_) / scale_; }
QPointF HairCanvas::toWidget(QPointF i) const { return origin_ + i * scale_; }

void HairCanvas::fitToWindow() {
    fit_ = true;
    update();
}

void HairCanvas::viewMoved() {
    interacting_ = true;
    settle_.start();  // restarts: the full groom is drawn once the view has rested a moment
}

void HairCanvas::panBy(QPointF delta) {
    viewMoved();
    origin_ += delta;
    fit_ = false;
    update();
}

void HairCanvas::zoomBy(double factor, QPointF anchor) {
    viewMoved();
    const QPointF at = toImage(anchor);
    scale_ = std::clamp(scale_ * factor, 0.02, 64.0);
    origin_ = anchor - at * scale_;
    fit_ = false;
    update();
}

void HairCanvas::buildOverlay() {
    overlayDirty_ = false;
    overlay_ = QImage();
    const int layer = session_->layer();
    const CanvasToolInfo tool = canvas_tool_info(tool_);
    if (!session_->hasDocument() || layer < 0 || tool.image < 0) return;
    const auto which = PaintSession::LayerImage(tool.image);
    const Image* map = session_->layerImage(layer, which);
    const bool matte = which == PaintSession::LayerImage::Matte;
    const bool holdout = which == PaintSession::LayerImage::Holdout;
    if (!map && !matte) return;  // no map or holdout yet: nothing changed anywhere
    const Image& photo = session_->photo();
    overlay_ = QImage(photo.width(), photo.height(), QImage::Format_RGBA8888);  // straight alpha
    for (int y = 0; y < photo.height(); ++y) {
        uchar* row = overlay_.scanLine(y);
        for (int x = 0; x < photo.width(); ++x) {
            // No matte: fur may grow everywhere (no tint); else tint where it may not. A holdout
            // tints where the fur is hidden; a map where it shortens or thins the fur.
            const float v = map ? std::clamp(map->at(x, y), 0.0f, 1.0f) : 1.0f;
            const float a = 0.45f * (holdout ? v : 1.0f - v);
            const int c = int(std::lround(255.0f * a));
            row[4 * x + 0] = uchar(matte ? 255 : holdout ? 200 : 40);
            row[4 * x + 1] = uchar(matte ? 40 : holdout ? 90 : 255);
            row[4 * x + 2] = uchar(holdout ? 255 : 0);
            row[4 * x + 3] = uchar(c);
        }
    }
}

CanvasToolInfo canvas_tool_info(CanvasTool tool) {
    using G = CanvasToolInfo::Gesture;
    using I = PaintSession::LayerImage;
    const QColor paint(255, 80, 60, 90), erase(80, 160, 255, 90), hide(200, 90, 255, 90), map(120, 255, 120, 90),
        sculpt(230, 230, 230, 70);
    switch (tool) {
        case CanvasTool::None: return {};
        case CanvasTool::MatteBrush: return {G::Drag, int(I::Matte), paint};
        case CanvasTool::MatteEraser: return {G::Drag, int(I::Matte), erase};
        case CanvasTool::SmartMatte: return {G::Box, int(I::Matte), paint};
        case CanvasTool::HoldoutBrush: return {G::Drag, int(I::Holdout), hide};
        case CanvasTool::HoldoutEraser: return {G::Drag, int(I::Holdout), erase};
        case CanvasTool::SmartHoldout: return {G::Box, int(I::Holdout), hide};
        case CanvasTool::LengthMap: return {G::Drag, int(I::Length), map};
        case CanvasTool::DensityMap: return {G::Drag, int(I::Density), map};
        case CanvasTool::PullDepth:
        case CanvasTool::PushDepth:
        case CanvasTool::SmoothDepth: return {G::Drag, -1, sculpt};
        case CanvasTool::Select: return {G::Click, -1, {}};
    }
    return {};
}

void HairCanvas::applyTool() {
    const float r = session_->brushRadius();
    const QRectF box = QRectF(mattePoints_.front(), mattePoints_.back()).normalized();
    using I = PaintSession::LayerImage;
    switch (tool_) {
        case CanvasTool::MatteBrush: session_->paintMatte(mattePoints_, r, false, I::Matte); break;
        case CanvasTool::MatteEraser: session_->paintMatte(mattePoints_, r, true, I::Matte); break;
        case CanvasTool::SmartMatte: session_->smartMatte(box, I::Matte); break;
        case CanvasTool::HoldoutBrush: session_->paintMatte(mattePoints_, r, false, I::Holdout); break;
        case CanvasTool::HoldoutEraser: session_->paintMatte(mattePoints_, r, true, I::Holdout); break;
        case CanvasTool::SmartHoldout: session_->smartMatte(box, I::Holdout); break;
        case CanvasTool::LengthMap: session_->paintMap(mattePoints_, r, I::Length, session_->mapValue()); break;
        case CanvasTool::DensityMap: session_->paintMap(mattePoints_, r, I::Density, session_->mapValue()); break;
        case CanvasTool::PullDepth: session_->sculptDepth(mattePoints_, r, PaintSession::Sculpt::Pull); break;
        case CanvasTool::PushDepth: session_->sculptDepth(mattePoints_, r, PaintSession::Sculpt::Push); break;
        case CanvasTool::SmoothDepth: session_->sculptDepth(mattePoints_, r, PaintSession::Sculpt::Smooth); break;
        case CanvasTool::None:
        case CanvasTool::Select: break;
    }
}

void HairCanvas::setRender(const Image& composite) {
    render_ = composite.empty() ? QImage() : to_qimage(composite).convertToFormat(QImage::Format_RGBA8888);
    renderDirty_ = true;
    update();
}

void HairCanvas::setShowFur(bool show) {
    showFur_ = show;
    update();
}

void HairCanvas::mousePressEvent(QMouseEvent* e) {
    cursor_ = e->position();
    if (e->button() == Qt::MiddleButton || (e->button() == Qt::LeftButton && spaceHeld_)) {
        panning_ = true;
        dragFrom_ = e->position();
    } else if (e->button() == Qt::LeftButton && (e->modifiers() & Qt::ShiftModifier)) {
        resizing_ = true;
        dragFrom_ = e->position();
        resizeFrom_ = session_->brushRadius();
    } else if (e->button() == Qt::LeftButton && tool_ == CanvasTool::Select) {
        session_->selectStrokeAt(toImage(e->position()));
    } else if (e->button() == Qt::LeftButton && tool_ != CanvasTool::None) {
        mattePoints_ = {toImage(e->position())};
    } else if (e->button() == Qt::LeftButton && eyedropper_) {
        session_->pickColour(toImage(e->position()));
    } else if (e->button() == Qt::LeftButton && !tabletDown_) {
        if (painting_) session_->endStroke();  // the last release was lost
        painting_ = true;
        session_->beginStroke(toImage(e->position()), 1.0f);
    }
    update();
}

void HairCanvas::mouseMoveEvent(QMouseEvent* e) {
    cursor_ = e->position();
    if (panning_) {
        panBy(e->position() - dragFrom_);
        dragFrom_ = e->position();
    } else if (resizing_) {
        session_->setBrushRadius(resizeFrom_ + float((e->position().x() - dragFrom_.x()) / scale_));
    } else if (painting_) {
        session_->extendStroke(toImage(e->position()), 1.0f);
    } else if (!mattePoints_.empty()) {
        mattePoints_.push_back(toImage(e->position()));
    }
    update();
}

void HairCanvas::mouseReleaseEvent(QMouseEvent* e) {
    if (!mattePoints_.empty() && e->button() == Qt::LeftButton) {
        mattePoints_.push_back(toImage(e->position()));
        applyTool();
        mattePoints_.clear();
    }
    if (painting_ && e->button() == Qt::LeftButton) {
        painting_ = false;
        session_->endStroke();
    }
    if (e->button() == Qt::MiddleButton || e->button() == Qt::LeftButton) panning_ = resizing_ = false;
    update();
}

void HairCanvas::tabletEvent(QTabletEvent* e) {
    cursor_ = e->position();
    const QPointF at = toImage(e->position());
    switch (e->type()) {
        case QEvent::TabletPress:
            tabletDown_ = true;
            // The pen's eraser end erases, whatever tool is chosen.
            if (e->pointerType() == QPointingDevice::PointerType::Eraser)
                session_->beginStroke(at, float(e->pressure()), Tool::Erase, QPointF(e->xTilt(), e->yTilt()));
            else session_->beginStroke(at, float(e->pressure()), std::nullopt, QPointF(e->xTilt(), e->yTilt()));
            break;
        case QEvent::TabletMove:
            if (tabletDown_) session_->extendStroke(at, float(e->pressure()), QPointF(e->xTilt(), e->yTilt()));
            break;
        case QEvent::TabletRelease:
            if (tabletDown_) session_->endStroke();
            tabletDown_ = false;
            break;
        default: break;
    }
    e->accept();  // no synthesized mouse events on top
    update();
}

void HairCanvas::zoomCentred(double factor) {
    zoomBy(factor, QPointF(width() / 2.0, height() / 2.0));
    update();
}

void HairCanvas::actualPixels() { zoomCentred(1.0 / scale_); }

void HairCanvas::wheelEvent(QWheelEvent* e) {
    zoomBy(std::pow(1.0015, e->angleDelta().y()), e->position());
    e->accept();
}

void HairCanvas::keyPressEvent(QKeyEvent* e) {
    switch (e->key()) {
        case Qt::Key_Space:
            if (!e->isAutoRepeat()) spaceHeld_ = true;
            break;
        // Zoom (1, +, -, F) and the brush size ([, ]) are the main window's View actions, so they
        // work whatever has the focus.
        case Qt::Key_Escape: session_->selectStroke(-1); break;
        case Qt::Key_Delete:
        case Qt::Key_Backspace: session_->deleteSelectedStroke(); break;
        default: QOpenGLWidget::keyPressEvent(e); return;
    }
    update();
}

void HairCanvas::keyReleaseEvent(QKeyEvent* e) {
    if (e->key() == Qt::Key_Space && !e->isAutoRepeat()) spaceHeld_ = false;
    QOpenGLWidget::keyReleaseEvent(e);
}

void HairCanvas::leaveEvent(QEvent*) {
    cursor_ = {-1e9, -1e9};
    update();
}

}  // namespace pelt::app
