// Issue 12 section 7: the live preview and the final render look alike. Each example project is
// opened in the app; the canvas's picture of it (the GL preview, under Xvfb with llvmpipe) and
// the renderer's composite of the same groom are compared as a compositor would: the mean colour
// over the fur (where the render's fur covers more than half a pixel), in CIEDE2000. And a
// layer's holdout hides its fur in the preview as in the render.
#include <QFileInfo>
#include <QSignalSpy>
#include <QTemporaryDir>
#include <QtTest>

#include <cmath>

#include "hair_canvas.hpp"
#include "main_window.hpp"
#include "paint_session.hpp"
#include "pelt/document_json.hpp"
#include "pelt/fidelity.hpp"
#include "pelt/image.hpp"
#include "pelt/image_io.hpp"
#include "pelt/pipeline.hpp"
#include "qt_warnings.hpp"

using pelt::app::MainWindow;

namespace {
constexpr int kTimeoutMs = 120000;

struct Means {
    pelt::Rgb preview{0, 0, 0}, render{0, 0, 0};
    long pixels = 0;
};

// Over the image pixels where the render's fur alpha > 0.5 (and `keep`), the mean linear colour
// of the canvas's picture there and of the render's composite.
template <class Keep>
Means fur_means(const QImage& grab, const pelt::app::HairCanvas* canvas, const pelt::RenderResult& r, Keep keep) {
    Means m;
    double p[3] = {0, 0, 0}, q[3] = {0, 0, 0};
    const double dpr = grab.devicePixelRatio();
    for (int y = 0; y < r.fur.height(); ++y)
        for (int x = 0; x < r.fur.width(); ++x) {
            if (r.fur.at(x, y, 3) <= 0.5f || !keep(x, y)) continue;
            const QPointF w = canvas->toWidget(QPointF(x + 0.5, y + 0.5));
            const int gx = int(w.x() * dpr), gy = int(w.y() * dpr);
            if (gx < 0 || gy < 0 || gx >= grab.width() || gy >= grab.height()) continue;
            const QRgb g = grab.pixel(gx, gy);
            p[0] += pelt::srgb_to_linear(float(qRed(g)) / 255.0f);
            p[1] += pelt::srgb_to_linear(float(qGreen(g)) / 255.0f);
            p[2] += pelt::srgb_to_linear(float(qBlue(g)) / 255.0f);
            const float* c = r.composite.pixel(x, y);
            for (int k = 0; k < 3; ++k) q[k] += c[k];
            ++m.pixels;
        }
    if (m.pixels == 0) return m;
    const double n = double(m.pixels);
    m.preview = {float(p[0] / n), float(p[1] / n), float(p[2] / n)};
    m.render = {float(q[0] / n), float(q[1] / n), float(q[2] / n)};
    return m;
}
}  // namespace

class PreviewLookTest : public QObject {
    Q_OBJECT

private slots:
    void initTestCase() {
        pelt::test::QtWarnings::install();
        window_ = std::make_unique<MainWindow>();
        window_->setErrorDialogsEnabled(false);
        window_->resize(1100, 800);
        window_->show();
        QVERIFY(QTest::qWaitForWindowExposed(window_.get()));
        QVERIFY2(window_->canvas(), "no OpenGL 3.3 core context: run under xvfb-run with Mesa");
    }

    void cleanupTestCase() {
        window_.reset();
        pelt::test::QtWarnings::uninstall();
    }

    void previewColourMatchesTheRender_data() {
        QTest::addColumn<QString>("project");
        for (const char* p : {"dog_cushion.pelt", "cat_regroomed.pelt", "portrait_moustache.pelt"}) QTest::newRow(p) << QString(p);
    }

    // The goal of issue 12: within 5 Delta E 2000 on each example.
    void previewColourMatchesTheRender() {
        QFETCH(QString, project);
        const Means m = openAndMeasure(QString(PELT_EXAMPLES) + "/" + project, [](int, int) { return true; });
        QVERIFY(m.pixels > 500);
        const double de = pelt::delta_e_2000(m.preview, m.render);
        qInfo("%s: preview %.4f %.4f %.4f, render %.4f %.4f %.4f over %ld fur pixels: %.2f Delta E 2000", qPrintable(project),
              m.preview.r, m.preview.g, m.preview.b, m.render.r, m.render.g, m.render.b, m.pixels, de);
        QVERIFY2(de < 5.0, qPrintable(QString("%1 Delta E").arg(de)));
    }

    // A layer's holdout (the squirrel's eye and the branch stub in front of it) hides its fur in
    // the preview as in the render: over the holdout the canvas shows the photo.
    void holdoutHidesTheFurInThePreview() {
        QTemporaryDir dir;
        pelt::Document doc;
        const std::string ex = PELT_EXAMPLES;
        doc.photo = ex + "/animal_squirrel.jpg";
        pelt::Layer l = pelt::new_layer(535, 426, pelt::LayerMode::Fill);
        l.matte = ex + "/squirrel_body.png";
        l.holdout = ex + "/squirrel_holdout.png";
        doc.layers.push_back(l);
        const QString path = dir.filePath("squirrel.json");
        pelt::save_document(doc, path.toStdString());
        auto* canvas = window_->canvas();
        const Means m = openAndMeasure(path, [](int, int) { return true; });
        QVERIFY(m.pixels > 5000);
        const pelt::Image& hold = window_->session()->growth()->scene.holdouts.at(0);
        QVERIFY(!hold.empty());
        const QImage with = canvas->grabSettled();
        canvas->setShowFur(false);
        const QImage photo = canvas->grabSettled();
        canvas->setShowFur(true);
        long held = 0, held_same = 0, fur = 0, fur_changed = 0;
        const pelt::Image& matte = window_->session()->growth()->scene.mattes.at(0);
        for (int y = 0; y < hold.height(); ++y)
            for (int x = 0; x < hold.width(); ++x) {
                const QPoint w = canvas->toWidget(QPointF(x + 0.5, y + 0.5)).toPoint();
                if (!with.rect().contains(w)) continue;
                const QRgb a = with.pixel(w), b = photo.pixel(w);
                const int d = std::abs(qRed(a) - qRed(b)) + std::abs(qGreen(a) - qGreen(b)) + std::abs(qBlue(a) - qBlue(b));
                if (hold.at(x, y) >= 0.999f) {
                    ++held;
                    held_same += d <= 3;
                } else if (matte.at(x, y) >= 0.999f && hold.at(x, y) <= 0.0f) {
                    ++fur;
                    fur_changed += d > 3;
                }
            }
        qInfo("holdout: %ld of %ld pixels show the photo; fur: %ld of %ld pixels changed", held_same, held, fur_changed, fur);
        QVERIFY(held > 1000);
        QVERIFY(double(held_same) > 0.99 * double(held));
        QVERIFY(double(fur_changed) > 0.5 * double(fur));  // fur where there is no holdout (its colour is the photo's: close)
    }

    // Issue 13 section 2: a long stroke drawn with the mouse, as an artist draws it: the live
    // preview while the brush moves (grown piece by piece) and the committed fur after the
    // release are the same fur: no seams between the pieces, no burst of hairs where it starts.
    void longStrokeLooksTheSameLiveAndCommitted() {
        auto* session = window_->session();
        auto* canvas = window_->canvas();
        QSignalSpy opened(session, &pelt::app::PaintSession::opened);
        QVERIFY(window_->openFile(QString(PELT_EXAMPLES) + "/cat_chelsea.png"));
        QTRY_VERIFY_WITH_TIMEOUT(opened.count() >= 1 && !session->busy(), kTimeoutMs);
        window_->viewTabs()->setCurrentWidget(canvas);
        // At 100 %, whatever room the docks leave the canvas: the pixels compared are the same.
        canvas->actualPixels();
        QTest::qWait(200);
        session->setBrushRadius(18.0f);
        // The brush of the photo's size (1.5 % of it: 5.5 px here), not of its strands (7.8 px), so
        // the live and committed pictures are compared at the hair length this test was made for.
        pelt::HairParams brush = session->brush();
        brush.length = pelt::new_layer(session->photo().width(), session->photo().height(), pelt::LayerMode::Strokes).defaults.length;
        session->setBrush(brush, "test brush");
        const QImage before = canvas->grabSettled();
        // A long arc across the cat, an event every 3 image pixels.
        std::vector<QPointF> path;
        for (int i = 0; i <= 120; ++i) {
            const double a = 3.44 + 2.54 * i / 120.0;
            path.emplace_back(225 + 120 * std::cos(a), 215 + 120 * std::sin(a));
        }
        QTest::mousePress(canvas, Qt::LeftButton, {}, canvas->toWidget(path.front()).toPoint());
        for (std::size_t i = 1; i < path.size(); ++i) {
            QTest::mouseMove(canvas, canvas->toWidget(path[i]).toPoint());
            QTest::qWait(6);
        }
        QTRY_VERIFY_WITH_TIMEOUT(!session->growing(), kTimeoutMs);
        QEvent leave(QEvent::Leave);
        QApplication::sendEvent(canvas, &leave);
        const QImage live = canvas->grabSettled();
        const std::size_t liveHairs = session->liveHairs().size();
        const int stride = canvas->liveStride();
        QTest::mouseRelease(canvas, Qt::LeftButton, {}, canvas->toWidget(path.back()).toPoint());
        QTRY_VERIFY_WITH_TIMEOUT(!session->busy(), kTimeoutMs);
        QApplication::sendEvent(canvas, &leave);
        const QImage committed = canvas->grabSettled();
        const std::size_t hairs = session->groom().size();
        if (const QByteArray dir = qgetenv("PELT_LOOK_DIR"); !dir.isEmpty()) {
            live.save(QString::fromLocal8Bit(dir) + "/long-stroke-live.png");
            committed.save(QString::fromLocal8Bit(dir) + "/long-stroke-committed.png");
            before.save(QString::fromLocal8Bit(dir) + "/long-stroke-before.png");
        }
        // Over the committed fur (where it changed the picture), the live picture has the same mean
        // colour and nearly the same pixels; its hairs are the committed ones but for the stroke's
        // round end (grown at the release).
        double diff = 0, lp[3] = {0, 0, 0}, cp[3] = {0, 0, 0};
        long n = 0;
        for (int y = 0; y < committed.height(); ++y)
            for (int x = 0; x < committed.width(); ++x) {
                const QRgb b = before.pixel(x, y), c = committed.pixel(x, y), l = live.pixel(x, y);
                if (std::abs(qRed(b) - qRed(c)) + std::abs(qGreen(b) - qGreen(c)) + std::abs(qBlue(b) - qBlue(c)) <= 6) continue;
                ++n;
                diff += (std::abs(qRed(l) - qRed(c)) + std::abs(qGreen(l) - qGreen(c)) + std::abs(qBlue(l) - qBlue(c))) / 3.0;
                const int lc[3] = {qRed(l), qGreen(l), qBlue(l)}, cc[3] = {qRed(c), qGreen(c), qBlue(c)};
                for (int k = 0; k < 3; ++k) {
                    lp[k] += pelt::srgb8_to_linear((unsigned char)lc[k]);
                    cp[k] += pelt::srgb8_to_linear((unsigned char)cc[k]);
                }
            }
        QVERIFY(n > 2000);
        const pelt::Rgb lm{float(lp[0] / n), float(lp[1] / n), float(lp[2] / n)}, cm{float(cp[0] / n), float(cp[1] / n), float(cp[2] / n)};
        const double de = pelt::delta_e_2000(lm, cm);
        qInfo("long stroke: %zu hairs live (every %d drawn), %zu committed; over %ld fur pixels the live picture is %.2f codes off, "
              "%.2f Delta E 2000 in the mean", liveHairs, stride, hairs, n, diff / double(n), de);
        QVERIFY(hairs > 10000);
        QVERIFY2(double(liveHairs) > 0.95 * double(hairs), "the live preview misses part of the stroke");
        QVERIFY(liveHairs <= hairs);
        QVERIFY2(de < 1.5, qPrintable(QString::number(de)));
        QVERIFY2(diff / double(n) < 6.0, qPrintable(QString::number(diff / double(n))));
    }

private:
    template <class Keep>
    Means openAndMeasure(const QString& path, Keep keep) {
        auto* session = window_->session();
        auto* canvas = window_->canvas();
        QSignalSpy opened(session, &pelt::app::PaintSession::opened);
        if (!window_->openFile(path)) return {};
        if (!QTest::qWaitFor([&] { return opened.count() >= 1 && !session->busy(); }, kTimeoutMs)) return {};
        canvas->fitToWindow();
        QTest::qWait(400);  // the view settles: every hair drawn, not the stand-in set of a moving view
        const QImage grab = canvas->grabSettled();
        // The render as the Render panel makes it (calibrated, dual scattering), at 4 samples.
        pelt::Groom groom = session->groom();
        pelt::LightRig rig = session->lights();
        pelt::RenderOptions opt = pelt::document_render_options(session->document());
        opt.samples_per_pixel = 4;
        const pelt::RenderResult r = pelt::render_scene(session->growth()->scene, groom, rig, opt, true, &session->document());
        // PELT_LOOK_DIR: keep both pictures to look at.
        if (const QByteArray dir = qgetenv("PELT_LOOK_DIR"); !dir.isEmpty()) {
            const QString base = QString::fromLocal8Bit(dir) + "/" + QFileInfo(path).completeBaseName();
            grab.save(base + "-preview.png");
            pelt::write_png((base + "-render.png").toStdString(), r.composite);
        }
        return fur_means(grab, canvas, r, keep);
    }

    std::unique_ptr<MainWindow> window_;
};

QTEST_MAIN(PreviewLookTest)
#include "test_preview_look.moc"
