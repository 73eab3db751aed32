// Issue 15 section 2: the canvas keeps the committed fur in image tiles at the view's scale, drawn
// progressively. These tests drive a canvas and its paint session directly (under Xvfb with
// llvmpipe) on the cat photo with a fill layer, and check what an artist would notice: a stroke
// and its undo redraw only the tiles they touch and leave the picture exactly as a redraw from
// scratch; moving the view reuses the tiles it has; dense fur drawn at a level of detail looks like
// every hair drawn; and growing and uploading a big groom keeps the window answering.
#include <QElapsedTimer>
#include <QTemporaryDir>
#include <QTimer>
#include <QtTest>

#include <algorithm>
#include <cmath>

#include "hair_canvas.hpp"
#include "paint_session.hpp"
#include "pelt/document_json.hpp"
#include "qt_image.hpp"
#include "qt_warnings.hpp"

using pelt::app::HairCanvas;
using pelt::app::PaintSession;

namespace {
constexpr int kTimeoutMs = 120000;

// Mean absolute difference (0-255, over RGB) of two grabs, and the share of pixels differing.
struct Diff {
    double mean = 0, changed = 0;
};
Diff diff(const QImage& a, const QImage& b, QRect where = QRect()) {
    const QImage x = a.convertToFormat(QImage::Format_RGB32), y = b.convertToFormat(QImage::Format_RGB32);
    if (where.isNull()) where = x.rect();
    where = where.intersected(x.rect());
    double sum = 0;
    long n = 0, changed = 0;
    for (int j = where.top(); j <= where.bottom(); ++j)
        for (int i = where.left(); i <= where.right(); ++i) {
            const QRgb p = x.pixel(i, j), q = y.pixel(i, j);
            const int d = std::abs(qRed(p) - qRed(q)) + std::abs(qGreen(p) - qGreen(q)) + std::abs(qBlue(p) - qBlue(q));
            sum += d / 3.0;
            changed += d > 0;
            ++n;
        }
    return {n ? sum / double(n) : 0.0, n ? double(changed) / double(n) : 0.0};
}
// From start() to stop(): the window's longest wait (the longest gap between the ticks of a 5 ms
// timer, which the event loop serves) and the frames a canvas draws.
struct WindowWatch {
    explicit WindowWatch(HairCanvas* canvas) {
        tick.setInterval(5);
        QObject::connect(&tick, &QTimer::timeout, &tick, [this] {
            const double now = ms();
            longest = std::max(longest, now - last);
            last = now;
        });
        QObject::connect(canvas, &HairCanvas::frameDrawn, &tick, [this] { ++frames; });
    }
    void start() {
        clock.start();
        last = longest = 0;
        frames = 0;
        tick.start();
    }
    void stop() { tick.stop(); }
    double ms() const { return double(clock.nsecsElapsed()) * 1e-6; }
    QElapsedTimer clock;
    QTimer tick;
    double last = 0, longest = 0;
    int frames = 0;
};
}  // namespace

class CanvasTilesTest : public QObject {
    Q_OBJECT

private slots:
    void initTestCase() {
        pelt::test::QtWarnings::install();
        session_ = std::make_unique<PaintSession>();
        canvas_ = std::make_unique<HairCanvas>(session_.get());
        canvas_->resize(900, 600);
        canvas_->show();
        QVERIFY(QTest::qWaitForWindowExposed(canvas_.get()));
    }

    void cleanup() { PELT_FAIL_ON_QT_WARNINGS(); }

    void cleanupTestCase() {
        canvas_.reset();
        session_.reset();
        pelt::test::QtWarnings::uninstall();
    }

    // Zoomed in so the view holds several tiles: a stroke in one corner is drawn into the tiles
    // it reaches (none drawn again from scratch), its undo redraws only where it was, and both
    // pictures are exactly what a redraw of every tile gives.
    void strokeAndUndoRedrawOnlyWhereTheyAre() {
        openFill(0.6f, 6.0f);
        canvas_->zoomBy(3.0, QPointF(450, 300));
        const QImage before = canvas_->grabSettled();
        QTRY_VERIFY_WITH_TIMEOUT(!canvas_->interacting(), 2000);
        const QImage rested = canvas_->grabSettled();
        QCOMPARE(rested, canvas_->grabSettled());  // nothing left to draw: the same frame again
        const int visible = visibleTiles();
        QVERIFY2(visible >= 4, qPrintable(QString::number(visible)));

        const int redraws0 = canvas_->tileRedraws(), renders0 = canvas_->tileRenders();
        const QPointF a = canvas_->toImage(QPointF(120, 120)), b = canvas_->toImage(QPointF(220, 150));
        session_->setBrushRadius(6.0f);
        session_->brush().density = 3.0f;
        session_->beginStroke(a, 1.0f);
        for (int i = 1; i <= 10; ++i) session_->extendStroke(a + (b - a) * (i / 10.0), 1.0f);
        session_->endStroke();
        QTRY_VERIFY_WITH_TIMEOUT(!session_->busy(), kTimeoutMs);
        const QImage painted = canvas_->grabSettled();
        if (qEnvironmentVariableIsSet("TILES_DEBUG")) {
            rested.save("/tmp/tiles/rested.png");
            painted.save("/tmp/tiles/painted.png");
            qInfo("stroke %zu hairs, groom %zu", session_->document().layers[0].strokes.size(), session_->groom().size());
        }
        QVERIFY2(diff(rested, painted, QRect(110, 110, 120, 50)).changed > 0.1, "the stroke shows");
        QVERIFY2(diff(rested, painted, QRect(500, 350, 400, 250)).changed == 0.0, "nothing changed far from the stroke");
        QCOMPARE(canvas_->tileRedraws(), redraws0);  // drawn over the tiles, none from scratch
        QVERIFY(canvas_->tileRenders() > renders0);
        canvas_->redrawAll();
        QCOMPARE(canvas_->grabSettled(), painted);

        const int redraws1 = canvas_->tileRedraws();
        session_->undoStack()->undo();
        const QImage undone = canvas_->grabSettled();
        const int redrawn = canvas_->tileRedraws() - redraws1;
        qInfo("undo redrew %d of %d visible tiles (only the stroke's area of each)", redrawn, visible);
        QVERIFY2(redrawn >= 1 && redrawn <= 2, qPrintable(QString::number(redrawn)));
        QCOMPARE(undone, rested);  // exactly the picture before the stroke
        canvas_->redrawAll();
        QCOMPARE(canvas_->grabSettled(), rested);
        Q_UNUSED(before);
    }

    // Panning keeps the tiles drawn (only the newly shown ones are drawn); a zoom shows the
    // previous scale's tiles stretched until its own are drawn.
    void movingTheViewReusesTiles() {
        canvas_->grabSettled();
        const int redraws0 = canvas_->tileRedraws();
        canvas_->panBy(QPointF(-60, 0));
        const QImage panned = canvas_->grabSettled();
        const int drawn = canvas_->tileRedraws() - redraws0;
        QVERIFY2(drawn < visibleTiles(), qPrintable(QString("%1 of %2 tiles drawn after a pan").arg(drawn).arg(visibleTiles())));
        canvas_->redrawAll();
        QCOMPARE(canvas_->grabSettled(), panned);

        const int reduced0 = canvas_->reducedFrames();
        canvas_->zoomBy(1.25, QPointF(450, 300));
        canvas_->grabFramebuffer();  // the zoom's first frame, while it moves: no tile of its scale yet
        QVERIFY(canvas_->reducedFrames() > reduced0);
        QVERIFY(canvas_->pendingTiles() > 0);
        QTRY_VERIFY_WITH_TIMEOUT(!canvas_->interacting(), 2000);
        const QImage zoomed = canvas_->grabSettled();
        QCOMPARE(canvas_->pendingTiles(), 0);
        canvas_->redrawAll();
        QCOMPARE(canvas_->grabSettled(), zoomed);
        canvas_->fitToWindow();
        canvas_->grabSettled();
    }

    // Opening a document whose fill grows about a million hairs: the growth and the upload's
    // vertices are built on workers and the tiles in steps, so the window keeps handling events
    // (a timer's ticks never wait long) and shows the picture over several frames.
    void bigGroomsDoNotBlockTheWindow() {
        WindowWatch watch(canvas_.get());
        watch.start();
        openFill(2.5f, 10.0f, false);
        watch.start();  // from the groom grown
        QTRY_VERIFY_WITH_TIMEOUT(session_->groom().size() > 0 && canvas_->settled() && canvas_->drawnHairs() == session_->groom().size(), kTimeoutMs);
        watch.stop();
        qInfo("%zu hairs: on screen after %d frames, the longest wait for the event loop %.0f ms", session_->groom().size(), watch.frames,
              watch.longest);
        QVERIFY(session_->groom().size() > 800000);
        QVERIFY2(watch.frames >= 5, qPrintable(QString::number(watch.frames)));
        QVERIFY2(watch.longest < 1000.0, qPrintable(QString("%1 ms").arg(watch.longest)));
    }

    // Dense fur (the million hairs above, about 250 fragments deep per pixel zoomed out to 0.3)
    // drawn at a level of detail: far fewer hairs, and a picture a compositor would not tell
    // from every hair drawn at the scale of a few pixels (4 x 4 means: mean difference under
    // 3 of 255 over the fur) and in brightness (within 2 %).
    void levelOfDetailKeepsTheLookOfDenseFur() {
        canvas_->zoomBy(0.3 / canvas_->scale(), QPointF(450, 300));  // 0.3 screen px per image px
        QTRY_VERIFY_WITH_TIMEOUT(!canvas_->interacting(), 2000);
        canvas_->setLevelOfDetail(false);
        std::size_t without = 0;
        QImage all;
        for (int i = 0; i < 10000; ++i) {
            all = canvas_->grabFramebuffer();
            without += canvas_->lastTileHairs();
            if (canvas_->settled()) break;
        }
        canvas_->setLevelOfDetail(true);
        std::size_t withLod = 0;
        QImage lod;
        for (int i = 0; i < 10000; ++i) {
            lod = canvas_->grabFramebuffer();
            withLod += canvas_->lastTileHairs();
            if (canvas_->settled()) break;
        }
        const QRect fur = QRect(canvas_->toWidget(QPointF(20, 20)).toPoint(), canvas_->toWidget(QPointF(430, 280)).toPoint());
        double sum = 0, la = 0, lb = 0;
        long n = 0;
        for (int y = fur.top(); y + 4 <= fur.bottom(); y += 4)
            for (int x = fur.left(); x + 4 <= fur.right(); x += 4) {
                double a[3] = {0, 0, 0}, b[3] = {0, 0, 0};
                for (int j = 0; j < 4; ++j)
                    for (int i = 0; i < 4; ++i) {
                        const QRgb p = all.pixel(x + i, y + j), q = lod.pixel(x + i, y + j);
                        a[0] += qRed(p), a[1] += qGreen(p), a[2] += qBlue(p);
                        b[0] += qRed(q), b[1] += qGreen(q), b[2] += qBlue(q);
                        la += qGray(p);
                        lb += qGray(q);
                    }
                sum += (std::abs(a[0] - b[0]) + std::abs(a[1] - b[1]) + std::abs(a[2] - b[2])) / 48.0;
                ++n;
            }
        const double mean = sum / double(std::max(1L, n));
        qInfo("level of detail on %zu hairs at %.2f px per image px: hairs drawn %zu (every one: %zu), 4 x 4 means differ by %.2f / 255,"
              " brightness %.4f of every hair's",
              session_->groom().size(), canvas_->scale(), withLod, without, mean, lb / la);
        QVERIFY2(double(withLod) < 0.75 * double(without), qPrintable(QString("%1 vs %2").arg(withLod).arg(without)));
        QVERIFY2(mean < 3.0, qPrintable(QString::number(mean)));
        QVERIFY2(std::abs(lb / la - 1.0) < 0.02, qPrintable(QString::number(lb / la)));
        canvas_->fitToWindow();
        canvas_->grabSettled();
    }

    // The upload of a whole groom is built on a worker, and a change of the groom in the middle
    // of it stops that worker and starts again: a stroke committed while a million hairs come in,
    // and its undo at once, while they come in again. The picture the canvas settles on is exactly
    // what a new canvas shows of the groom as it is, every hair drawn. After the redo it is drawn
    // as a stroke over the tiles, where a new canvas has the stroke in its last chunk (blended in
    // another order) and samples its colour gains from other hairs: within a quarter of a code
    // on average.
    void aChangeOfTheGroomDuringTheUploadStartsItAgain() {
        const std::size_t chunksBefore = canvas_->uploadedChunks();
        // Held after its first chunk, so that the changes come while it is under way on any machine.
        canvas_->holdUpload(1);
        openFill(2.5f, 10.0f, false);
        const std::size_t fill = session_->groom().size();
        QVERIFY(fill > 800000);
        QVERIFY2(canvas_->drawnHairs() < fill, "the upload is still under way when the stroke begins");
        bool committed = false, uploadingAtCommit = false;
        const auto c = connect(session_.get(), &PaintSession::strokeCommitted, this, [&] {
            committed = true;
            uploadingAtCommit = canvas_->drawnHairs() < fill;
        });
        session_->setBrushRadius(12.0f);
        session_->beginStroke(QPointF(120, 150), 1.0f);
        for (int i = 1; i <= 8; ++i) session_->extendStroke(QPointF(120 + 6 * i, 150), 1.0f);
        session_->endStroke();
        QTRY_VERIFY_WITH_TIMEOUT(committed, kTimeoutMs);
        disconnect(c);
        QVERIFY(session_->groom().size() > fill);
        QVERIFY2(uploadingAtCommit, "the stroke was committed after the upload had finished: this test needs it during");
        QVERIFY2(canvas_->drawnHairs() < fill, "the undo comes while the upload runs again");
        session_->undoStack()->undo();
        QCOMPARE(session_->groom().size(), fill);
        canvas_->holdUpload(0);
        const QImage undone = canvas_->grabSettled();
        QCOMPARE(canvas_->drawnHairs(), fill);
        QVERIFY(canvas_->uploadedChunks() >= chunksBefore + fill / 131072);  // built on the worker
        QCOMPARE(undone, freshCanvasPicture());
        session_->undoStack()->redo();
        const QImage redone = canvas_->grabSettled();
        QCOMPARE(canvas_->drawnHairs(), session_->groom().size());
        const Diff d = diff(redone, freshCanvasPicture());
        qInfo("after the redo, against a new canvas: mean difference %.4f / 255, %.3f %% of pixels differ", d.mean, 100.0 * d.changed);
        QVERIFY2(d.mean < 0.25, qPrintable(QString::number(d.mean)));
        QVERIFY(diff(undone, redone).changed > 0.0005);
    }

    // An undo right after a stroke, while the stroke is still being drawn into the tiles over a
    // million hairs (it used to overflow the stack): the picture is the one before the stroke.
    void anUndoWhileTheStrokeIsDrawnIntoTheTiles() {
        openFill(2.5f, 10.0f);
        canvas_->fitToWindow();
        const QImage before = canvas_->grabSettled();
        bool committed = false;
        const auto c = connect(session_.get(), &PaintSession::strokeCommitted, this, [&] { committed = true; });
        session_->setBrushRadius(40.0f);
        session_->brush().density = 2.0f;
        session_->beginStroke(QPointF(120, 150), 1.0f);
        for (int i = 1; i <= 40; ++i) session_->extendStroke(QPointF(120 + 5 * i, 150), 1.0f);
        session_->endStroke();
        QTRY_VERIFY_WITH_TIMEOUT(committed, kTimeoutMs);
        disconnect(c);
        canvas_->drawFrameNow();  // the stroke's drawing into the tiles begins
        QVERIFY2(!canvas_->settled(), "the stroke is still being drawn into the tiles when it is undone");
        session_->undoStack()->undo();
        canvas_->drawFrameNow();
        QCOMPARE(canvas_->grabSettled(), before);
    }

    // At rest the tiles are drawn between frames, with no repaint until one is whole: a change of
    // everything (as of the lights) over a million hairs comes in through those steps, the
    // window answering meanwhile, and ends on exactly the picture of a redraw frame by frame.
    void atRestTilesAreDrawnBetweenFrames() {
        openFill(2.5f, 10.0f);
        canvas_->fitToWindow();
        canvas_->redrawAll();
        const QImage reference = canvas_->grabSettled();
        const int steps = canvas_->tileStepsBetweenFrames();
        WindowWatch watch(canvas_.get());
        watch.start();
        canvas_->invalidateFurCache();
        QTRY_VERIFY_WITH_TIMEOUT(canvas_->settled(), kTimeoutMs);
        watch.stop();
        const int between = canvas_->tileStepsBetweenFrames() - steps;
        qInfo("every tile redrawn: %d steps between frames, %d frames, the longest wait for the event loop %.0f ms", between, watch.frames,
              watch.longest);
        QVERIFY(between >= 1);
        QVERIFY2(watch.frames < between + 8, qPrintable(QString("%1 frames for %2 steps").arg(watch.frames).arg(between)));
        QVERIFY2(watch.longest < 1000.0, qPrintable(QString("%1 ms").arg(watch.longest)));
        QCOMPARE(canvas_->grabFramebuffer(), reference);
    }

    // The photo's texture is built on a worker (its 8-bit levels and their mipmaps) and uploaded
    // over frames: what shows, magnified and shrunk to a quarter (its mipmaps), is the photo.
    // The mean of the screen pixels over the middle of the photo against the photo's 8-bit codes
    // there: within 1.5 codes (bilinear filtering and the box-filtered levels).
    void thePhotoShowsAtEveryScale() {
        openFill(0.6f, 6.0f);
        canvas_->setShowFur(false);
        const QImage photo = pelt::app::to_qimage(session_->photo()).convertToFormat(QImage::Format_RGB32);
        auto compare = [&](const char* what) {
            const QImage shown = canvas_->grabSettled().convertToFormat(QImage::Format_RGB32);
            const QRect ir(photo.width() / 4, photo.height() / 4, photo.width() / 2, photo.height() / 2);  // its middle
            double sa[3] = {0, 0, 0}, sb[3] = {0, 0, 0};
            // The screen pixels whose centres fall in the image region, against that region.
            long na = 0, nb = 0;
            for (int y = 0; y < shown.height(); ++y)
                for (int x = 0; x < shown.width(); ++x) {
                    const QPointF c = canvas_->toImage(QPointF(x + 0.5, y + 0.5));
                    if (c.x() < ir.left() || c.y() < ir.top() || c.x() >= ir.right() + 1 || c.y() >= ir.bottom() + 1) continue;
                    const QRgb p = shown.pixel(x, y);
                    sa[0] += qRed(p), sa[1] += qGreen(p), sa[2] += qBlue(p);
                    ++na;
                }
            for (int y = ir.top(); y <= ir.bottom(); ++y)
                for (int x = ir.left(); x <= ir.right(); ++x) {
                    const QRgb p = photo.pixel(x, y);
                    sb[0] += qRed(p), sb[1] += qGreen(p), sb[2] += qBlue(p);
                    ++nb;
                }
            QVERIFY(na > 100 && nb > 100);
            for (int c = 0; c < 3; ++c)
                QVERIFY2(std::abs(sa[c] / na - sb[c] / nb) < 1.5,
                         qPrintable(QString("%1: channel %2 shows %3, the photo %4").arg(what).arg(c).arg(sa[c] / na).arg(sb[c] / nb)));
        };
        canvas_->fitToWindow();
        compare("fitted (magnified)");
        const double k = 0.25 / canvas_->scale();
        canvas_->zoomBy(k, QPointF(450, 300));
        QTRY_VERIFY_WITH_TIMEOUT(!canvas_->interacting(), 2000);
        QVERIFY(std::abs(canvas_->scale() - 0.25) < 1e-6);
        compare("a quarter (mipmaps)");
        canvas_->setShowFur(true);
        canvas_->fitToWindow();
    }

private:
    // A document on the cat with one fill layer of that density and length, opened and (unless
    // told not to) on screen.
    void openFill(float density, float length, bool wait = true) {
        pelt::Document doc;
        doc.photo = std::string(PELT_EXAMPLES) + "/cat_chelsea.png";
        pelt::Layer fill;
        fill.mode = pelt::LayerMode::Fill;
        fill.defaults.length = length;
        fill.defaults.density = density;
        doc.layers.push_back(fill);
        const QString path = dir_.path() + QString("/fill_%1.json").arg(++docs_);
        pelt::save_document(doc, path.toStdString());
        bool opened = false;
        const auto c = connect(session_.get(), &PaintSession::opened, this, [&] { opened = true; });
        session_->open(path);
        if (wait) {
            QTRY_VERIFY_WITH_TIMEOUT(opened && !session_->busy(), kTimeoutMs);
            canvas_->grabSettled();
        } else {
            QTRY_VERIFY_WITH_TIMEOUT(opened, kTimeoutMs);
        }
        disconnect(c);
    }

    // What a new canvas of the same size, on the same session, shows once settled.
    QImage freshCanvasPicture() {
        HairCanvas other(session_.get());
        other.resize(canvas_->size());
        other.show();
        if (!QTest::qWaitForWindowExposed(&other)) return {};
        return other.grabSettled();
    }

    int visibleTiles() const {
        const double s = canvas_->scale() * canvas_->devicePixelRatioF();
        const QPointF a = canvas_->toImage(QPointF(0, 0)), b = canvas_->toImage(QPointF(canvas_->width(), canvas_->height()));
        const double x0 = std::max(0.0, a.x()), y0 = std::max(0.0, a.y()), x1 = std::min(451.0, b.x()), y1 = std::min(300.0, b.y());
        const int nx = int(std::floor((x1 * s - 1e-6) / 512)) - int(std::floor(x0 * s / 512)) + 1;
        const int ny = int(std::floor((y1 * s - 1e-6) / 512)) - int(std::floor(y0 * s / 512)) + 1;
        return nx * ny;
    }

    QTemporaryDir dir_;
    int docs_ = 0;
    std::unique_ptr<PaintSession> session_;
    std::unique_ptr<HairCanvas> canvas_;
};

QTEST_MAIN(CanvasTilesTest)
#include "test_canvas_tiles.moc"
