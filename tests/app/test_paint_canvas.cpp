// The painting canvas under Xvfb (xcb platform, Mesa llvmpipe): a stroke given as mouse events
// grows hairs that the OpenGL preview shows inside the stroke's footprint and nowhere far from
// it; undo removes exactly them, redo brings the same hairs back; open, paint, save, reopen gives
// the same document and hairs; a failed save reports an error and leaves the file as it was.
#include <QElapsedTimer>
#include <QFile>
#include <QPointingDevice>
#include <QTabletEvent>
#include <QGroupBox>
#include <QDoubleSpinBox>
#include <QAction>
#include <QTabWidget>
#include <QComboBox>
#include <QSlider>
#include <QListWidget>
#include <QProcess>
#include <QCheckBox>
#include <QSpinBox>
#include <QLabel>
#include <QProgressBar>
#include <QRegularExpression>
#include <QSignalSpy>
#include <QTemporaryDir>
#include <QUndoStack>
#include <QtTest>

#include "qt_warnings.hpp"

#include <mutex>

#include "brush_panel.hpp"
#include "depth_panel.hpp"
#include "hair_canvas.hpp"
#include "layers_panel.hpp"
#include "lights_panel.hpp"
#include "main_window.hpp"
#include "paint_session.hpp"
#include "render_panel.hpp"
#include "pelt/document_json.hpp"
#include "pelt/fidelity.hpp"
#include "pelt/image_io.hpp"
#include "pelt/pipeline.hpp"

using pelt::app::MainWindow;

namespace {
constexpr int kTimeoutMs = 60000;
constexpr int kW = 240, kH = 160;


// A warm, mid-grey photo with a gentle gradient: fur over it shows as a change of pixels.
pelt::Image photo() {
    pelt::Image img(kW, kH, 4, 1.0f);
    for (int y = 0; y < kH; ++y)
        for (int x = 0; x < kW; ++x) {
            const float v = 0.15f + 0.1f * float(x) / float(kW) + 0.05f * float(y) / float(kH);
            img.at(x, y, 0) = v * 1.3f;
            img.at(x, y, 1) = v;
            img.at(x, y, 2) = v * 0.7f;
        }
    return img;
}

// Share of the pixels in an image-space rectangle where two grabs differ by more than `tol`.
double changed(const QImage& a, const QImage& b, const pelt::app::HairCanvas* c, QRectF image_rect, int tol = 12) {
    const QRect r = QRectF(c->toWidget(image_rect.topLeft()), c->toWidget(image_rect.bottomRight())).toRect() & a.rect();
    const double dpr = a.devicePixelRatio();
    long n = 0, d = 0;
    for (int y = r.top(); y <= r.bottom(); ++y)
        for (int x = r.left(); x <= r.right(); ++x) {
            const QRgb p = a.pixel(int(x * dpr), int(y * dpr)), q = b.pixel(int(x * dpr), int(y * dpr));
            ++n;
            if (std::abs(qRed(p) - qRed(q)) + std::abs(qGreen(p) - qGreen(q)) + std::abs(qBlue(p) - qBlue(q)) > tol) ++d;
        }
    return n ? double(d) / double(n) : 0.0;
}
}  // namespace

class PaintCanvasTest : public QObject {
    Q_OBJECT

private slots:
    void initTestCase() {
        pelt::test::QtWarnings::install();
        QVERIFY(dir_.isValid());
        photoPath_ = dir_.filePath("photo.png");
        pelt::write_png(photoPath_.toStdString(), photo());
        window_ = std::make_unique<MainWindow>();
        window_->setErrorDialogsEnabled(false);
        window_->resize(1000, 700);
        window_->show();
        QVERIFY(QTest::qWaitForWindowExposed(window_.get()));
        QVERIFY2(window_->canvas(), "no OpenGL 3.3 core context: run under xvfb-run with Mesa");
        PELT_FAIL_ON_QT_WARNINGS();
    }

    void cleanup() { PELT_FAIL_ON_QT_WARNINGS(); }

    void cleanupTestCase() {
        window_.reset();
        PELT_FAIL_ON_QT_WARNINGS();
        pelt::test::QtWarnings::uninstall();
    }

    void opensPhotoInTheCanvas() {
        QSignalSpy opened(window_->session(), &pelt::app::PaintSession::opened);
        QVERIFY(window_->openFile(photoPath_));
        QTRY_VERIFY_WITH_TIMEOUT(opened.count() == 1, kTimeoutMs);
        QCOMPARE(window_->session()->photo().width(), kW);
        QCOMPARE(window_->session()->document().layers.size(), std::size_t(1));
        QCOMPARE(window_->session()->groom().size(), std::size_t(0));
        // A new document's brush and layer follow the photo (issue 12 section 6, issue 30
        // section 2): the radius its size, the hair length the strands it shows (within a third
        // and three times the size's), colour from the photo, a calm relief.
        auto* session = window_->session();
        QCOMPARE(session->brushRadius(), pelt::new_brush_radius(kW, kH));
        pelt::Layer fresh = pelt::new_layer(kW, kH, pelt::LayerMode::Strokes);
        pelt::apply_strand_length(fresh, pelt::estimate_strand_scale(pelt::read_image(photoPath_.toStdString())).dash_px, kW, kH);
        QCOMPARE(session->document().layers[0].defaults.length, fresh.defaults.length);
        QCOMPARE(session->document().layers[0].defaults.clump_size, fresh.defaults.clump_size);
        QCOMPARE(session->brush().photo_colour, 1.0f);
        QVERIFY(session->document().depth == pelt::new_document_depth());
        // The tests below were written for a larger brush, longer hair and the default relief on
        // this small photo: they paint with those.
        session->setBrushRadius(16.0f);
        pelt::HairParams brush = session->brush();
        brush.length = pelt::HairParams{}.length;
        brush.clump_size = pelt::HairParams{}.clump_size;
        session->setBrush(brush, "test brush");
        QSignalSpy rebuilt(session, &pelt::app::PaintSession::rebuilt);
        session->setDepthSettings(pelt::DepthSettings{});
        QTRY_VERIFY_WITH_TIMEOUT(rebuilt.count() >= 1 && !session->busy(), kTimeoutMs);
        session->undoStack()->clear();
    }

    void strokeGrowsHairsUnderTheBrushAndUndoRemovesThem() {
        auto* canvas = window_->canvas();
        auto* session = window_->session();
        window_->viewTabs()->setCurrentWidget(canvas);
        canvas->fitToWindow();
        QApplication::processEvents();
        session->setBrushRadius(10.0f);
        // Blue fur, not the photo's colour, so the test can tell fur from photo.
        session->brush().photo_colour = 0.0f;
        session->brush().root_colour = {0.02f, 0.05f, 0.2f};
        session->brush().tip_colour = {0.1f, 0.3f, 0.9f};
        QEvent leave(QEvent::Leave);
        QApplication::sendEvent(canvas, &leave);  // no brush outline in the grabs
        const QImage before = canvas->grabSettled();

        // A left-to-right stroke across the middle, as mouse events.
        const QPointF from(40, 80), to(200, 80);
        QTest::mousePress(canvas, Qt::LeftButton, {}, canvas->toWidget(from).toPoint());
        for (int i = 1; i <= 24; ++i) {
            const QPointF p = from + (to - from) * (double(i) / 24.0);
            QTest::mouseMove(canvas, canvas->toWidget(p).toPoint());
            QTest::qWait(4);
        }
        QTest::mouseRelease(canvas, Qt::LeftButton, {}, canvas->toWidget(to).toPoint());
        QTRY_VERIFY_WITH_TIMEOUT(!session->busy(), kTimeoutMs);
        QCOMPARE(session->document().layers[0].strokes.size(), std::size_t(1));
        const std::size_t hairs = session->groom().size();
        QVERIFY2(hairs > 500, qPrintable(QString::number(hairs)));
        QVERIFY(window_->isWindowModified());
        // Every root lies within the brush's reach of the stroke.
        for (std::size_t h = 0; h < hairs; ++h) {
            const pelt::P3 r = session->groom().root(h);
            QVERIFY(r.x > from.x() - 12 && r.x < to.x() + 12 && std::abs(r.y - 80.0f) < 12.0f);
        }

        QApplication::sendEvent(canvas, &leave);
        const QImage after = canvas->grabSettled();
        QCOMPARE(canvas->drawnHairs(), hairs);
        const double inside = changed(before, after, canvas, QRectF(60, 75, 120, 10));
        const double far = changed(before, after, canvas, QRectF(0, 0, kW, 40)) + changed(before, after, canvas, QRectF(0, 125, kW, 35));
        QVERIFY2(inside > 0.5, qPrintable(QString("fur covers %1 of the footprint").arg(inside)));
        QVERIFY2(far < 0.001, qPrintable(QString("%1 of the far pixels changed").arg(far)));

        // Undo removes exactly those hairs; the canvas shows the photo again.
        const pelt::Groom painted = session->groom();
        session->undoStack()->undo();
        QCOMPARE(session->groom().size(), std::size_t(0));
        QVERIFY(session->document().layers[0].strokes.empty());
        const QImage undone = canvas->grabSettled();
        QVERIFY(changed(before, undone, canvas, QRectF(0, 0, kW, kH), 0) == 0.0);
        // Redo brings back the same hairs.
        session->undoStack()->redo();
        QVERIFY(session->groom() == painted);
        QCOMPARE(canvas->grabSettled(), after);

        // A second stroke right after the first adds to it.
        const QPointF a(60, 30), b(180, 40);
        QTest::mousePress(canvas, Qt::LeftButton, {}, canvas->toWidget(a).toPoint());
        for (int i = 1; i <= 12; ++i) QTest::mouseMove(canvas, canvas->toWidget(a + (b - a) * (double(i) / 12.0)).toPoint());
        QTest::mouseRelease(canvas, Qt::LeftButton, {}, canvas->toWidget(b).toPoint());
        QTRY_VERIFY_WITH_TIMEOUT(!session->busy(), kTimeoutMs);
        QCOMPARE(session->document().layers[0].strokes.size(), std::size_t(2));
        QVERIFY(session->groom().size() > hairs + 100);
        session->undoStack()->undo();
        QVERIFY(session->groom() == painted);

        // Erase across the middle of the stroke: the hairs rooted there go; undo brings them back.
        session->setTool(pelt::Tool::Erase);
        const QPointF e0(120, 55), e1(120, 105);
        QTest::mousePress(canvas, Qt::LeftButton, {}, canvas->toWidget(e0).toPoint());
        for (int i = 1; i <= 10; ++i) QTest::mouseMove(canvas, canvas->toWidget(e0 + (e1 - e0) * (double(i) / 10.0)).toPoint());
        QTest::mouseRelease(canvas, Qt::LeftButton, {}, canvas->toWidget(e1).toPoint());
        QTRY_VERIFY_WITH_TIMEOUT(!session->busy(), kTimeoutMs);
        session->setTool(pelt::Tool::Grow);
        QCOMPARE(session->document().layers[0].strokes.size(), std::size_t(2));
        QCOMPARE(session->document().layers[0].strokes[1].tool, pelt::Tool::Erase);
        std::size_t near = 0;
        for (std::size_t h = 0; h < session->groom().size(); ++h) near += std::abs(session->groom().root(h).x - 120.0f) < 5.0f;
        QCOMPARE(near, std::size_t(0));
        QVERIFY(session->groom().size() < painted.size());
        QVERIFY(session->groom().size() > painted.size() / 2);
        session->undoStack()->undo();
        QVERIFY(session->groom() == painted);
        QCOMPARE(session->document().layers[0].strokes.size(), std::size_t(1));
    }

    // While a stroke is drawn a frame redraws only what changed (the new hairs, the brush outline)
    // and keeps the rest; dense fur is previewed by every k-th hair. Both must look exactly like a
    // frame drawn from scratch, during the stroke and after it.
    void partialFramesMatchAFullRedraw() {
        auto* canvas = window_->canvas();
        auto* session = window_->session();
        const std::size_t committed = session->groom().size();
        const float density = session->brush().density;
        session->brush().density = 30.0f;
        struct Restore {  // a failed check mid-stroke must not leave the next tests a stroke held down
            pelt::app::HairCanvas* canvas;
            pelt::app::PaintSession* session;
            float density;
            std::size_t committed;
            ~Restore() {
                if (session->stroking()) QTest::mouseRelease(canvas, Qt::LeftButton, {}, QPoint(10, 10));
                QTRY_VERIFY_WITH_TIMEOUT(!session->busy(), kTimeoutMs);
                while (session->groom().size() > committed && session->undoStack()->canUndo()) session->undoStack()->undo();
                session->brush().density = density;
            }
        } restore{canvas, session, density, committed};
        const QImage before = canvas->grabSettled();
        const int partial0 = canvas->partialFrames();
        const QPointF from(40, 130), to(200, 130);
        QTest::mousePress(canvas, Qt::LeftButton, {}, canvas->toWidget(from).toPoint());
        for (int i = 1; i <= 16; ++i) {
            QTest::mouseMove(canvas, canvas->toWidget(from + (to - from) * (double(i) / 16.0)).toPoint());
            QTest::qWait(4);
        }
        // Every live hair grown so far is in the canvas.
        QTRY_VERIFY_WITH_TIMEOUT(!session->growing() && session->livePoints() > 10 &&
                                     canvas->drawnHairs() == committed + session->liveHairs().size(), kTimeoutMs);
        QTest::qWait(50);
        QVERIFY2(canvas->liveStride() > 1, qPrintable(QString::number(canvas->liveStride())));
        QVERIFY(canvas->partialFrames() > partial0);
        const QImage kept = canvas->grabSettled();
        canvas->redrawAll();
        QCOMPARE(canvas->grabSettled(), kept);
        // The preview shows fur over the part drawn so far.
        const double covered = changed(before, kept, canvas, QRectF(60, 126, 100, 8));
        QVERIFY2(covered > 0.5, qPrintable(QString("the preview covers %1 of the footprint").arg(covered)));

        QTest::mouseRelease(canvas, Qt::LeftButton, {}, canvas->toWidget(to).toPoint());
        QTRY_VERIFY_WITH_TIMEOUT(!session->busy(), kTimeoutMs);
        QTRY_COMPARE_WITH_TIMEOUT(canvas->drawnHairs(), session->groom().size(), kTimeoutMs);  // drawn whole
        // The brush outline moves over the finished stroke: partial frames again.
        for (int i = 0; i < 6; ++i) {
            QTest::mouseMove(canvas, canvas->toWidget(QPointF(60 + 15 * i, 120)).toPoint());
            QTest::qWait(10);
        }
        const QImage hover = canvas->grabSettled();
        canvas->redrawAll();
        QCOMPARE(canvas->grabSettled(), hover);
        session->undoStack()->undo();
        QCOMPARE(session->groom().size(), committed);
        QEvent leave(QEvent::Leave);
        QApplication::sendEvent(canvas, &leave);
    }

    // The Select tool: a click picks the stroke under it; the brush dock then shows and edits
    // that stroke; each edit is one undoable step (a slider's run of changes merged); its hairs
    // change and undo brings the old ones back exactly. Delete removes it, undoably.
    void selectedStrokeIsEditedUndoably() {
        auto* canvas = window_->canvas();
        auto* session = window_->session();
        QCOMPARE(session->document().layers[0].strokes.size(), std::size_t(1));
        const pelt::Groom painted = session->groom();
        const pelt::Stroke stroke = session->document().layers[0].strokes[0];
        const int steps = session->undoStack()->index();
        auto* select = window_->findChild<QAction*>("toolSelect");
        QVERIFY(select);
        select->trigger();
        QTest::mouseClick(canvas, Qt::LeftButton, {}, canvas->toWidget(QPointF(120, 20)).toPoint());
        QCOMPARE(session->selectedStroke(), -1);
        QTest::mouseClick(canvas, Qt::LeftButton, {}, canvas->toWidget(QPointF(120, 84)).toPoint());
        QCOMPARE(session->selectedStroke(), 0);
        auto* box = window_->findChild<QGroupBox*>("brushBox");
        QVERIFY(box && box->title().startsWith("Selected stroke 1"));
        auto* length = window_->findChild<QDoubleSpinBox*>("length");
        QVERIFY(std::abs(length->value() - double(stroke.params.length)) < 0.051);

        // Twice as long, in two changes: one step in the history; the stroke's hairs grow longer.
        length->setValue(double(stroke.params.length) * 1.5);
        length->setValue(double(stroke.params.length) * 2.0);
        QCOMPARE(session->undoStack()->index(), steps + 1);
        QCOMPARE(session->undoStack()->text(steps), QString("Stroke length"));
        QTRY_VERIFY_WITH_TIMEOUT(!session->busy(), kTimeoutMs);
        QCOMPARE(session->document().layers[0].strokes[0].params.length, stroke.params.length * 2.0f);
        QCOMPARE(session->groom().size(), painted.size());  // the same roots, only longer
        double was = 0, now = 0;
        for (std::size_t h = 0; h < painted.size(); ++h) {
            was += double(painted.length(h));
            now += double(session->groom().length(h));
        }
        QVERIFY2(now > 1.7 * was, qPrintable(QString("%1 -> %2").arg(was).arg(now)));
        QTRY_COMPARE_WITH_TIMEOUT(canvas->drawnHairs(), painted.size(), kTimeoutMs);
        session->undoStack()->undo();
        QTRY_VERIFY_WITH_TIMEOUT(!session->busy(), kTimeoutMs);
        QVERIFY(session->groom() == painted);
        QVERIFY(session->document().layers[0].strokes[0] == stroke);
        QVERIFY(std::abs(length->value() - double(stroke.params.length)) < 0.051);  // the dock follows

        // Delete, undoably; Escape deselects and the dock shows the brush again.
        QTest::keyClick(canvas, Qt::Key_Delete);
        QTRY_VERIFY_WITH_TIMEOUT(!session->busy(), kTimeoutMs);
        QVERIFY(session->document().layers[0].strokes.empty());
        QCOMPARE(session->groom().size(), std::size_t(0));
        session->undoStack()->undo();
        QTRY_VERIFY_WITH_TIMEOUT(!session->busy(), kTimeoutMs);
        QVERIFY(session->groom() == painted);
        QTest::mouseClick(canvas, Qt::LeftButton, {}, canvas->toWidget(QPointF(120, 84)).toPoint());
        QCOMPARE(session->selectedStroke(), 0);
        QTest::keyClick(canvas, Qt::Key_Escape);
        QCOMPARE(session->selectedStroke(), -1);
        QVERIFY(box->title().startsWith("Grow brush"));
        window_->findChild<QAction*>("toolComb")->trigger();
        QVERIFY(box->title().startsWith("Comb brush"));  // the dock names the tool that paints
        window_->findChild<QAction*>("toolGrow")->trigger();
        QVERIFY(box->title().startsWith("Grow brush"));
    }

    // Brush parameters are the active layer's defaults: a change is an undoable step (a run of
    // changes to one parameter merged), saved with the document.
    void brushChangesAreUndoable() {
        auto* session = window_->session();
        auto* density = window_->findChild<QDoubleSpinBox*>("density");
        QVERIFY(density);
        const float before = session->brush().density;
        const int steps = session->undoStack()->index();
        density->setValue(3.0);
        density->setValue(3.5);
        QCOMPARE(session->undoStack()->index(), steps + 1);
        QCOMPARE(session->undoStack()->text(steps), QString("Brush density"));
        QCOMPARE(session->brush().density, 3.5f);
        QCOMPARE(session->document().layers[0].defaults.density, 3.5f);
        QVERIFY(window_->isWindowModified());
        session->undoStack()->undo();
        QCOMPARE(session->brush().density, before);
        QCOMPARE(session->document().layers[0].defaults.density, before);
        QVERIFY(std::abs(density->value() - double(before)) < 0.006);
        session->undoStack()->redo();
        QCOMPARE(session->brush().density, 3.5f);
        session->undoStack()->undo();
        QTRY_VERIFY_WITH_TIMEOUT(!session->busy(), kTimeoutMs);
    }

    // The dock's smoothing goes with the next stroke, and a selected stroke's can be changed
    // afterwards (undoably; its hairs regrow along the smoother path).
    void smoothingGoesWithTheStroke() {
        auto* canvas = window_->canvas();
        auto* session = window_->session();
        auto* smoothing = window_->findChild<QDoubleSpinBox*>("smoothing");
        QVERIFY(smoothing);
        const pelt::Groom painted = session->groom();
        const float before = session->smoothing();
        smoothing->setValue(0.9);
        QCOMPARE(session->smoothing(), 0.9f);
        QTest::mousePress(canvas, Qt::LeftButton, {}, canvas->toWidget(QPointF(60, 140)).toPoint());
        for (int i = 1; i <= 6; ++i) QTest::mouseMove(canvas, canvas->toWidget(QPointF(60 + 12 * i, 140 + (i % 2) * 6)).toPoint());
        QTest::mouseRelease(canvas, Qt::LeftButton, {}, canvas->toWidget(QPointF(132, 140)).toPoint());
        QTRY_VERIFY_WITH_TIMEOUT(!session->busy(), kTimeoutMs);
        QCOMPARE(session->document().layers[0].strokes.back().smoothing, 0.9f);
        session->undoStack()->undo();
        QTRY_VERIFY_WITH_TIMEOUT(!session->busy(), kTimeoutMs);
        smoothing->setValue(double(before));

        session->selectStroke(0);
        const float was = session->document().layers[0].strokes[0].smoothing;
        smoothing->setValue(0.0);
        QCOMPARE(session->document().layers[0].strokes[0].smoothing, 0.0f);
        QCOMPARE(session->undoStack()->text(session->undoStack()->index() - 1), QString("Stroke smoothing"));
        QCOMPARE(session->smoothing(), before);  // the brush's own is untouched
        QTRY_VERIFY_WITH_TIMEOUT(!session->busy(), kTimeoutMs);
        session->undoStack()->undo();
        QTRY_VERIFY_WITH_TIMEOUT(!session->busy(), kTimeoutMs);
        QCOMPARE(session->document().layers[0].strokes[0].smoothing, was);
        QVERIFY(session->groom() == painted);
        session->selectStroke(-1);
        QVERIFY(std::abs(smoothing->value() - double(before)) < 0.006);
    }

    void photoDirectionBrushFollowsTheStrandsAsTheDocumentWill() {
        // The brush's Direction set to the photo's strands: the stroke records it, and the hairs
        // grown live (the field computed on the growth's worker before the scene has it) are the
        // ones the document grows when it is loaded again: nothing jumps after the stroke.
        auto* canvas = window_->canvas();
        auto* session = window_->session();
        auto* direction = window_->findChild<QComboBox*>("strokeDirection");
        QVERIFY(direction && direction->isEnabled());
        QCOMPARE(direction->currentIndex(), 0);
        emit direction->activated(1);
        QVERIFY(session->strokeDirection() == pelt::StrokeDirection::Photo);
        const std::size_t before = session->groom().size();
        QTest::mousePress(canvas, Qt::LeftButton, {}, canvas->toWidget(QPointF(50, 60)).toPoint());
        for (int i = 1; i <= 10; ++i) QTest::mouseMove(canvas, canvas->toWidget(QPointF(50 + 12 * i, 60 + 3 * i)).toPoint());
        QTest::mouseRelease(canvas, Qt::LeftButton, {}, canvas->toWidget(QPointF(170, 90)).toPoint());
        QTRY_VERIFY_WITH_TIMEOUT(!session->busy(), kTimeoutMs);
        const pelt::Layer& layer = session->document().layers[0];
        QVERIFY(layer.strokes.back().direction == pelt::StrokeDirection::Photo);
        if (!qEnvironmentVariableIsEmpty("PELT_LOOK_DIR"))  // a picture of the window, to look at
            window_->grab().save(qEnvironmentVariable("PELT_LOOK_DIR") + "/photo-direction-brush.png");
        QVERIFY(session->groom().size() > before + 200);
        const pelt::Scene scene = pelt::load_scene(session->document(), "painted");
        QVERIFY(scene.maps[0].orientation);
        const pelt::Groom again = pelt::grow_scene(scene, {}, &session->lights());
        QCOMPARE(again.size(), session->groom().size());
        QVERIFY(again.points.size() == session->groom().points.size());
        bool same = true;
        for (std::size_t i = 0; i < again.points.size() && same; ++i) {
            const pelt::HairPoint &a = again.points[i], &b = session->groom().points[i];
            same = a.x == b.x && a.y == b.y && a.z == b.z;
        }
        QVERIFY2(same, "the hairs grown live differ from the document's");
        // Along the stroke again, for the tests after this one.
        session->undoStack()->undo();
        QTRY_VERIFY_WITH_TIMEOUT(!session->busy(), kTimeoutMs);
        emit direction->activated(0);
        QVERIFY(session->strokeDirection() == pelt::StrokeDirection::Stroke);
    }

    // A pen: pressure and tilt reach the stroke's points (a leaning pen lays the hair flatter,
    // tested in core); the eraser end erases whatever tool is chosen.
    void tabletPressureAndTiltReachTheStroke() {
        auto* canvas = window_->canvas();
        auto* session = window_->session();
        const pelt::Groom painted = session->groom();
        QPointingDevice pen("test pen", 4242, QInputDevice::DeviceType::Stylus, QPointingDevice::PointerType::Pen,
                            QInputDevice::Capability::Position | QInputDevice::Capability::Pressure |
                                QInputDevice::Capability::XTilt | QInputDevice::Capability::YTilt,
                            1, 2);
        QPointingDevice eraser("test pen eraser", 4243, QInputDevice::DeviceType::Stylus, QPointingDevice::PointerType::Eraser,
                               QInputDevice::Capability::Position | QInputDevice::Capability::Pressure, 1, 2);
        auto send = [&](const QPointingDevice& dev, QEvent::Type type, QPointF image, qreal pressure, float tx, float ty) {
            const QPointF w = canvas->toWidget(image);
            QTabletEvent e(type, &dev, w, canvas->mapToGlobal(w), pressure, tx, ty, 0, 0, 0, Qt::NoModifier,
                           type == QEvent::TabletMove ? Qt::NoButton : Qt::LeftButton,
                           type == QEvent::TabletRelease ? Qt::NoButton : Qt::LeftButton);
            QApplication::sendEvent(canvas, &e);
        };
        send(pen, QEvent::TabletPress, QPointF(60, 120), 0.8, 40, -10);
        for (int i = 1; i <= 8; ++i) send(pen, QEvent::TabletMove, QPointF(60 + 10 * i, 120), 0.8, 40, -10);
        send(pen, QEvent::TabletRelease, QPointF(140, 120), 0.0, 40, -10);
        QTRY_VERIFY_WITH_TIMEOUT(!session->busy(), kTimeoutMs);
        const auto& strokes = session->document().layers[0].strokes;
        QCOMPARE(strokes.size(), std::size_t(2));
        QVERIFY(strokes[1].points.size() >= 8);
        for (const pelt::StrokePoint& p : strokes[1].points) {
            QCOMPARE(p.tilt_x, 40.0f);
            QCOMPARE(p.tilt_y, -10.0f);
            QVERIFY(std::abs(p.pressure - 0.8f) < 1e-6f);
        }
        QVERIFY(session->groom().size() > painted.size());
        // Tilt off: the points are upright.
        session->undoStack()->undo();
        session->setUseTilt(false);
        send(pen, QEvent::TabletPress, QPointF(60, 120), 0.8, 40, -10);
        send(pen, QEvent::TabletMove, QPointF(100, 120), 0.8, 40, -10);
        send(pen, QEvent::TabletRelease, QPointF(100, 120), 0.0, 40, -10);
        QTRY_VERIFY_WITH_TIMEOUT(!session->busy(), kTimeoutMs);
        session->setUseTilt(true);
        QCOMPARE(session->document().layers[0].strokes.back().points.front().tilt_x, 0.0f);
        session->undoStack()->undo();
        // The eraser end over the first stroke erases.
        send(eraser, QEvent::TabletPress, QPointF(120, 60), 1.0, 0, 0);
        send(eraser, QEvent::TabletMove, QPointF(120, 100), 1.0, 0, 0);
        send(eraser, QEvent::TabletRelease, QPointF(120, 100), 0.0, 0, 0);
        QTRY_VERIFY_WITH_TIMEOUT(!session->busy(), kTimeoutMs);
        QCOMPARE(session->document().layers[0].strokes.back().tool, pelt::Tool::Erase);
        QVERIFY(session->groom().size() < painted.size());
        session->undoStack()->undo();
        QVERIFY(session->groom() == painted);
    }

    void saveAndReopenGiveTheSameDocument() {
        auto* session = window_->session();
        const pelt::Document painted = session->document();
        const pelt::Groom hairs = session->groom();
        const QString project = dir_.filePath("painted.pelt");
        QVERIFY(window_->saveProject(project));
        QVERIFY(!window_->isWindowModified());
        QSignalSpy opened(session, &pelt::app::PaintSession::opened);
        QVERIFY(window_->openFile(project));
        QTRY_VERIFY_WITH_TIMEOUT(opened.count() == 1, kTimeoutMs);
        const pelt::Document& back = session->document();
        QCOMPARE(back.layers.size(), painted.layers.size());
        QVERIFY(back.layers[0].strokes == painted.layers[0].strokes);
        QVERIFY(back.layers[0].defaults == painted.layers[0].defaults);
        QVERIFY(back.depth == painted.depth);
        QVERIFY(back.lights == painted.lights);
        // The hairs grown from the saved strokes are the hairs that were painted.
        QVERIFY(session->groom() == hairs);
    }

    void layersAreEditedUndoably() {
        auto* session = window_->session();
        auto* layers = window_->layersPanel();
        const std::size_t hairs = session->groom().size();
        QVERIFY(hairs > 0);
        QSignalSpy rebuilt(session, &pelt::app::PaintSession::rebuilt);
        // Hide the painted layer: its hairs go.
        layers->setLayerVisible(0, false);
        QTRY_VERIFY_WITH_TIMEOUT(rebuilt.count() >= 1 && !session->busy(), kTimeoutMs);
        QCOMPARE(session->groom().size(), std::size_t(0));
        QCOMPARE(layers->list()->item(0)->checkState(), Qt::Unchecked);
        // Add a layer on top: it becomes the one strokes go to.
        layers->addLayer();
        QTRY_VERIFY_WITH_TIMEOUT(rebuilt.count() >= 2 && !session->busy(), kTimeoutMs);
        QCOMPARE(session->document().layers.size(), std::size_t(2));
        QCOMPARE(session->layer(), 1);
        QCOMPARE(layers->list()->count(), 2);
        layers->renameLayer(1, "Whiskers");
        QTRY_VERIFY_WITH_TIMEOUT(!session->busy(), kTimeoutMs);
        QCOMPARE(session->document().layers[1].name, std::string("Whiskers"));
        // Undo all three: the document and its hairs are as before.
        for (int i = 0; i < 3; ++i) session->undoStack()->undo();
        QTRY_VERIFY_WITH_TIMEOUT(!session->busy(), kTimeoutMs);
        QCOMPARE(session->document().layers.size(), std::size_t(1));
        QVERIFY(session->document().layers[0].visible);
        QCOMPARE(session->groom().size(), hairs);
    }

    void eyedropperTakesThePhotosColour() {
        auto* session = window_->session();
        auto* canvas = window_->canvas();
        const pelt::HairParams before = session->brush();
        canvas->setEyedropper(true);
        QTest::mouseClick(canvas, Qt::LeftButton, {}, canvas->toWidget(QPointF(30, 140)).toPoint());
        canvas->setEyedropper(false);
        const pelt::HairParams& b = session->brush();
        QCOMPARE(b.photo_colour, 0.0f);
        // An albedo: in [0, 1], not black, the root darker than the tip as before.
        for (float c : {b.tip_colour.r, b.tip_colour.g, b.tip_colour.b}) QVERIFY(c > 0.02f && c <= 1.0f);
        QVERIFY(b.root_colour.r < b.tip_colour.r);
        // Off the photo nothing is picked.
        const pelt::Rgb tip = b.tip_colour;
        QVERIFY(!session->pickColour(QPointF(-5, -5)));
        QVERIFY(session->brush().tip_colour == tip);
        QCOMPARE(session->document().layers[0].strokes.size(), std::size_t(1));  // no stroke painted
        // The pick is an undoable change of the brush (the layer's defaults).
        QCOMPARE(session->undoStack()->text(session->undoStack()->index() - 1), QString("Pick colour"));
        QVERIFY(session->document().layers[0].defaults.tip_colour == tip);
        session->undoStack()->undo();
        QVERIFY(session->brush() == before);
    }

    void matteEraserKeepsFurOut() {
        auto* session = window_->session();
        auto* canvas = window_->canvas();
        const pelt::Groom before = session->groom();
        QSignalSpy rebuilt(session, &pelt::app::PaintSession::rebuilt);
        session->setBrushRadius(8.0f);
        canvas->setCanvasTool(pelt::app::CanvasTool::MatteEraser);
        const QPointF a(120, 50), b(120, 110);
        QTest::mousePress(canvas, Qt::LeftButton, {}, canvas->toWidget(a).toPoint());
        for (int i = 1; i <= 8; ++i) QTest::mouseMove(canvas, canvas->toWidget(a + (b - a) * (double(i) / 8.0)).toPoint());
        QTest::mouseRelease(canvas, Qt::LeftButton, {}, canvas->toWidget(b).toPoint());
        canvas->setCanvasTool(pelt::app::CanvasTool::None);
        QTRY_VERIFY_WITH_TIMEOUT(rebuilt.count() >= 1 && !session->busy(), kTimeoutMs);
        QVERIFY(session->document().layers[0].matte.rfind("data:image/png;base64,", 0) == 0);
        // With a matte tool chosen the matte shows: red over where fur may not grow.
        canvas->setCanvasTool(pelt::app::CanvasTool::MatteBrush);
        QEvent leave(QEvent::Leave);
        QApplication::sendEvent(canvas, &leave);
        const QImage tinted = canvas->grabSettled();
        QVERIFY(canvas->showingOverlay());
        canvas->setCanvasTool(pelt::app::CanvasTool::None);
        const QImage plain = canvas->grabSettled();
        QVERIFY(!canvas->showingOverlay());
        const QPoint in = canvas->toWidget(QPointF(120, 80)).toPoint(), outside = canvas->toWidget(QPointF(200, 80)).toPoint();
        const double dpr = tinted.devicePixelRatio();
        auto px = [&](const QImage& im, QPoint p) { return im.pixel(int(p.x() * dpr), int(p.y() * dpr)); };
        QVERIFY(qRed(px(tinted, in)) > qRed(px(plain, in)) + 20);   // erased: tinted red
        QCOMPARE(px(tinted, outside), px(plain, outside));           // still in the matte: unchanged
        std::size_t near = 0;
        for (std::size_t h = 0; h < session->groom().size(); ++h) near += std::abs(session->groom().root(h).x - 120.0f) < 6.0f;
        QCOMPARE(near, std::size_t(0));
        // (The matte also becomes the depth's region, so the hairs elsewhere are regrown on a
        // slightly different surface: their number is not compared.)
        QVERIFY(session->groom().size() > before.size() / 3);
        session->undoStack()->undo();
        QTRY_VERIFY_WITH_TIMEOUT(!session->busy(), kTimeoutMs);
        QVERIFY(session->document().layers[0].matte.empty());
        QVERIFY(session->groom() == before);
    }

    // Issue 12 section 4: the holdout brush paints what lies in front of the layer's fur: one
    // undoable step, kept in the document; the hairs still grow under it.
    void holdoutBrushPaintsUndoably() {
        auto* session = window_->session();
        auto* canvas = window_->canvas();
        const pelt::Groom before = session->groom();
        QSignalSpy rebuilt(session, &pelt::app::PaintSession::rebuilt);
        session->setBrushRadius(8.0f);
        canvas->setCanvasTool(pelt::app::CanvasTool::HoldoutBrush);
        const QPointF a(120, 50), b(120, 110);
        QTest::mousePress(canvas, Qt::LeftButton, {}, canvas->toWidget(a).toPoint());
        for (int i = 1; i <= 8; ++i) QTest::mouseMove(canvas, canvas->toWidget(a + (b - a) * (double(i) / 8.0)).toPoint());
        QTest::mouseRelease(canvas, Qt::LeftButton, {}, canvas->toWidget(b).toPoint());
        QTRY_VERIFY_WITH_TIMEOUT(rebuilt.count() >= 1 && !session->busy(), kTimeoutMs);
        canvas->grabSettled();
        QVERIFY(canvas->showingOverlay());  // the holdout tinted while its tool is chosen
        canvas->setCanvasTool(pelt::app::CanvasTool::None);
        QVERIFY(session->document().layers[0].holdout.rfind("data:image/png;base64,", 0) == 0);
        QVERIFY(session->document().layers[0].matte.empty());  // the matte is untouched
        QCOMPARE(session->undoStack()->text(session->undoStack()->index() - 1), QString("Holdout brush"));
        const pelt::Image* h = session->layerImage(0, pelt::app::PaintSession::LayerImage::Holdout);
        QVERIFY(h);
        QVERIFY(h->at(120, 80) > 0.99f);
        QCOMPARE(h->at(200, 80), 0.0f);
        QCOMPARE(session->groom().size(), before.size());  // hairs grow under it, hidden
        session->undoStack()->undo();
        QTRY_VERIFY_WITH_TIMEOUT(!session->busy(), kTimeoutMs);
        QVERIFY(session->document().layers[0].holdout.empty());
        QVERIFY(!session->layerImage(0, pelt::app::PaintSession::LayerImage::Holdout));
        QVERIFY(session->groom() == before);
    }

    // Issue 31: undo and redo of a holdout (its tint, and the fur it hides) show the new state in
    // one step: every frame drawn meanwhile is the picture before or the picture after, never the
    // tint without the fur's change or part of the tiles redrawn.
    void undoAndRedoShowNoHalfState() {
        auto* session = window_->session();
        auto* canvas = window_->canvas();
        session->setBrushRadius(10.0f);
        canvas->setCanvasTool(pelt::app::CanvasTool::HoldoutBrush);
        QEvent leave(QEvent::Leave);
        QApplication::sendEvent(canvas, &leave);  // no brush outline in the pictures compared
        const QImage plain = canvas->grabSettled();
        QSignalSpy rebuilt(session, &pelt::app::PaintSession::rebuilt);
        const QPointF a(90, 40), b(150, 120);
        QTest::mousePress(canvas, Qt::LeftButton, {}, canvas->toWidget(a).toPoint());
        for (int i = 1; i <= 10; ++i) QTest::mouseMove(canvas, canvas->toWidget(a + (b - a) * (double(i) / 10.0)).toPoint());
        QTest::mouseRelease(canvas, Qt::LeftButton, {}, canvas->toWidget(b).toPoint());
        QApplication::sendEvent(canvas, &leave);
        QTRY_VERIFY_WITH_TIMEOUT(rebuilt.count() >= 1 && !session->busy(), kTimeoutMs);
        const QImage held = canvas->grabSettled();
        QVERIFY(held != plain);
        // Frames as the artist sees them while the change comes in: each one the old picture or
        // the new one.
        auto watch = [&](const QImage& from) {
            std::vector<QImage> frames;
            QElapsedTimer t;
            t.start();
            while (t.elapsed() < kTimeoutMs) {
                frames.push_back(canvas->grabFramebuffer());
                if (!session->busy() && canvas->settled() && !canvas->holdingPicture()) break;
                QTest::qWait(5);
            }
            const QImage to = canvas->grabSettled();
            int mixed = 0, old = 0;
            for (const QImage& f : frames) {
                old += f == from;
                mixed += f != from && f != to;
            }
            qInfo("%zu frames: %d the old picture, %d neither", frames.size(), old, mixed);
            if (const QByteArray dir = qgetenv("PELT_LOOK_DIR"); !dir.isEmpty()) {
                static int call = 0;
                ++call;
                from.save(QString("%1/hold-%2-from.png").arg(QString::fromLocal8Bit(dir)).arg(call));
                to.save(QString("%1/hold-%2-to.png").arg(QString::fromLocal8Bit(dir)).arg(call));
                for (std::size_t i = 0; i < frames.size(); ++i)
                    frames[i].save(QString("%1/hold-%2-frame%3.png").arg(QString::fromLocal8Bit(dir)).arg(call).arg(i));
            }
            return std::pair{mixed, to};
        };
        const std::size_t heldBefore = canvas->heldFrames();
        session->undoStack()->undo();
        const auto [mixedUndo, undone] = watch(held);
        QCOMPARE(mixedUndo, 0);
        QVERIFY(undone != held);
        session->undoStack()->redo();
        const auto [mixedRedo, redone] = watch(undone);
        QCOMPARE(mixedRedo, 0);
        QCOMPARE(redone, held);  // the same picture as when it was painted
        session->undoStack()->undo();
        QTRY_VERIFY_WITH_TIMEOUT(!session->busy(), kTimeoutMs);
        canvas->setCanvasTool(pelt::app::CanvasTool::None);
        const QImage was = canvas->grabSettled();

        // A change whose hairs take a while to come in (here the canvas's upload of them held
        // after its first chunk, as a big document's would take seconds): the old picture stays,
        // whole, until the new one is; then the new one at once.
        std::vector<pelt::Layer> layers = session->document().layers;
        pelt::Layer dense;
        dense.name = "Dense";
        dense.mode = pelt::LayerMode::Fill;
        dense.defaults.density = 8.0f;
        dense.defaults.length = 5.0f;
        layers.push_back(dense);
        canvas->holdUpload(1);
        session->editLayers(layers, int(layers.size()) - 1, "Dense fill");
        QTRY_VERIFY_WITH_TIMEOUT(!session->busy(), kTimeoutMs);
        QVERIFY2(session->groom().size() > 2 * 131072, qPrintable(QString::number(session->groom().size())));
        int changed = 0;
        for (int i = 0; i < 10; ++i) {
            changed += canvas->grabFramebuffer() != was;
            QTest::qWait(10);
        }
        QCOMPARE(changed, 0);
        QVERIFY(canvas->holdingPicture());
        canvas->holdUpload(0);
        // The upload, then every tile drawn anew (without the hold one frame here shows some of
        // the tiles new and some old).
        const auto [mixedFill, filled] = watch(was);
        QCOMPARE(mixedFill, 0);
        QVERIFY(!canvas->holdingPicture());
        QVERIFY(filled != was);
        session->undoStack()->undo();
        QTRY_VERIFY_WITH_TIMEOUT(!session->busy(), kTimeoutMs);
        canvas->grabSettled();
        QVERIFY(canvas->heldFrames() > heldBefore);
    }

    // Issue 13 section 5: the zoom and brush-size keys work while a dock control has the focus
    // (they are window-wide View actions), and a text field still takes the keys it types.
    void zoomKeysWorkWhileADockControlHasFocus() {
        auto* canvas = window_->canvas();
        auto* session = window_->session();
        auto* radius = window_->findChild<QDoubleSpinBox*>("brushRadius");
        QVERIFY(radius);
        QSlider* button = nullptr;  // a visible brush dock slider
        for (QSlider* s : window_->findChildren<QSlider*>())
            if (!button && s->isVisible() && s->isEnabled()) button = s;
        QVERIFY(button);
        window_->activateWindow();
        QVERIFY(QTest::qWaitForWindowActive(window_.get()));
        button->setFocus();
        QTRY_VERIFY(button->hasFocus());
        const double before = canvas->scale();
        QTest::keyClick(button, Qt::Key_Plus);
        QVERIFY2(canvas->scale() > 1.2 * before, qPrintable(QString("%1 -> %2").arg(before).arg(canvas->scale())));
        QTest::keyClick(button, Qt::Key_1);
        QCOMPARE(canvas->scale(), 1.0);
        const float r = session->brushRadius();
        QTest::keyClick(button, Qt::Key_BracketRight);
        QVERIFY(session->brushRadius() > r);
        QTest::keyClick(button, Qt::Key_BracketLeft);
        QVERIFY(std::abs(session->brushRadius() - r) < 1e-3f);
        QTest::keyClick(button, Qt::Key_F);
        canvas->grabSettled();  // the fit is applied when the canvas paints
        QVERIFY(canvas->scale() != 1.0);
        // A spin box being typed into keeps its minus sign and digits.
        radius->setFocus();
        radius->selectAll();
        const double zoom = canvas->scale();
        QTest::keyClicks(radius, "12");
        QCOMPARE(canvas->scale(), zoom);
        QCOMPARE(radius->text().left(2), QString("12"));
        radius->setValue(16);
        // Ctrl+1 goes back to the Paint tab from any other (Ctrl+2 .. Ctrl+4).
        auto* tabs = window_->findChild<QTabWidget*>();
        QVERIFY(tabs);
        QTest::keyClick(button, Qt::Key_3, Qt::ControlModifier);
        QCOMPARE(tabs->currentIndex(), 2);
        QTest::keyClick(window_.get(), Qt::Key_1, Qt::ControlModifier);
        QCOMPARE(tabs->currentWidget(), static_cast<QWidget*>(canvas));
        canvas->setFocus();
        canvas->fitToWindow();
    }

    // Issue 31: the keys of a painting program (Krita's defaults): B the brush, E the eraser, = and
    // the keypad's + and - zoom, before/after on \ (a key no painter's tool has); the brush dock
    // names the tool chosen and shows only what it uses; the brush outline follows [ and ] at once.
    void toolsAndKeysAsAPainterExpects() {
        auto* canvas = window_->canvas();
        auto* session = window_->session();
        window_->activateWindow();
        QVERIFY(QTest::qWaitForWindowActive(window_.get()));
        canvas->setFocus();
        auto* box = window_->brushPanel()->findChild<QGroupBox*>("brushBox");
        auto* length = window_->brushPanel()->findChild<QSlider*>("lengthSlider");
        auto* radius = window_->brushPanel()->findChild<QDoubleSpinBox*>("brushRadius");
        QVERIFY(box && length && radius);
        QTest::keyClick(canvas, Qt::Key_H);  // the holdout brush: its words, its radius, no fur sliders
        QVERIFY2(box->title().startsWith("Holdout brush"), qPrintable(box->title()));
        QVERIFY(radius->isVisible() && !length->isVisible());
        QTest::keyClick(canvas, Qt::Key_S);  // the smart matte's box has no radius either
        QVERIFY(box->title().startsWith("Smart matte") && !radius->isVisible());
        QTest::keyClick(canvas, Qt::Key_E);
        QVERIFY(session->tool() == pelt::Tool::Erase && box->title().startsWith("Erase brush"));
        QVERIFY(!length->isVisible());
        QTest::keyClick(canvas, Qt::Key_B);
        QVERIFY(session->tool() == pelt::Tool::Grow && canvas->canvasTool() == pelt::app::CanvasTool::None);
        QVERIFY(box->title().startsWith("Grow brush") && length->isVisible());
        // Before/after on \, and back.
        auto* fur = window_->findChild<QAction*>("showFur");
        QVERIFY(fur && fur->isChecked());
        QTest::keyClick(canvas, Qt::Key_Backslash);
        QVERIFY(!fur->isChecked());
        QTest::keyClick(canvas, Qt::Key_Backslash);
        QVERIFY(fur->isChecked());
        // Zoom: =, the keypad's + and -.
        double z = canvas->scale();
        QTest::keyClick(canvas, Qt::Key_Equal);
        QVERIFY2(canvas->scale() > 1.2 * z, qPrintable(QString("%1 -> %2").arg(z).arg(canvas->scale())));
        z = canvas->scale();
        QTest::keyClick(canvas, Qt::Key_Plus, Qt::KeypadModifier);
        QVERIFY(canvas->scale() > 1.2 * z);
        z = canvas->scale();
        QTest::keyClick(canvas, Qt::Key_Minus, Qt::KeypadModifier);
        QVERIFY(canvas->scale() < 0.9 * z);
        canvas->fitToWindow();
        // The outline grows with ] while the pointer stands still.
        QTest::mouseMove(canvas, canvas->rect().center());
        const QImage small = canvas->grabSettled();
        QTest::keyClick(canvas, Qt::Key_BracketRight);
        QTest::keyClick(canvas, Qt::Key_BracketRight);
        const QImage large = canvas->grabSettled();
        QVERIFY(small != large);
        QTest::keyClick(canvas, Qt::Key_BracketLeft);
        QTest::keyClick(canvas, Qt::Key_BracketLeft);
        QEvent leave(QEvent::Leave);
        QApplication::sendEvent(canvas, &leave);
    }

    // Issue 13 section 5: the smart matte and smart holdout tint their image while chosen; the
    // eyedropper draws no brush circle.
    void smartToolsTintAndTheEyedropperHasNoRing() {
        auto* canvas = window_->canvas();
        canvas->setCanvasTool(pelt::app::CanvasTool::MatteEraser);  // make sure a matte exists to tint
        const QPointF a(20, 20), b(20, 40);
        QSignalSpy rebuilt(window_->session(), &pelt::app::PaintSession::rebuilt);
        QTest::mousePress(canvas, Qt::LeftButton, {}, canvas->toWidget(a).toPoint());
        QTest::mouseMove(canvas, canvas->toWidget(b).toPoint());
        QTest::mouseRelease(canvas, Qt::LeftButton, {}, canvas->toWidget(b).toPoint());
        QTRY_VERIFY_WITH_TIMEOUT(rebuilt.count() >= 1 && !window_->session()->busy(), kTimeoutMs);
        canvas->setCanvasTool(pelt::app::CanvasTool::SmartMatte);
        canvas->grabSettled();
        QVERIFY(canvas->showingOverlay());
        canvas->setCanvasTool(pelt::app::CanvasTool::None);
        window_->session()->undoStack()->undo();
        QTRY_VERIFY_WITH_TIMEOUT(!window_->session()->busy(), kTimeoutMs);
        // The eyedropper: a frame with the pointer over the canvas equals one without it.
        canvas->setEyedropper(true);
        const QPoint at = canvas->toWidget(QPointF(120, 80)).toPoint();
        QTest::mouseMove(canvas, at);
        const QImage with = canvas->grabSettled();
        QEvent leave(QEvent::Leave);
        QApplication::sendEvent(canvas, &leave);
        const QImage without = canvas->grabSettled();
        canvas->setEyedropper(false);
        QCOMPARE(with, without);
    }

    // Issue 13 section 5: a preset sets the brush's hair parameters and leaves its radius (a tool
    // setting, relative to the photo), as the user guide says.
    void presetsLeaveTheBrushRadius() {
        auto* session = window_->session();
        auto* presets = window_->findChild<QComboBox*>("brushPresets");
        QVERIFY(presets);
        const int i = presets->findText("Long fur");
        QVERIFY(i >= 0);
        session->setBrushRadius(11.0f);
        const pelt::HairParams before = session->brush();
        emit presets->activated(i);
        QCOMPARE(session->brushRadius(), 11.0f);
        QCOMPARE(session->brush().length, 30.0f);  // the preset's length
        session->undoStack()->undo();
        QVERIFY(session->brush() == before);
        session->setBrushRadius(16.0f);
    }

    void lengthMapShortensTheFur() {
        auto* session = window_->session();
        const pelt::Groom before = session->groom();
        auto mean_length = [&](const pelt::Groom& g) {
            double sum = 0;
            int n = 0;
            for (std::size_t h = 0; h < g.size(); ++h)
                if (std::abs(g.root(h).x - 120.0f) < 20.0f) sum += g.length(h), ++n;
            return n ? sum / n : 0.0;
        };
        QSignalSpy rebuilt(session, &pelt::app::PaintSession::rebuilt);
        session->paintMap({QPointF(120, 40), QPointF(120, 120)}, 30.0f, pelt::app::PaintSession::LayerImage::Length, 0.3f);
        QTRY_VERIFY_WITH_TIMEOUT(rebuilt.count() >= 1 && !session->busy(), kTimeoutMs);
        QVERIFY(!session->document().layers[0].modulation.length.empty());
        const double was = mean_length(before), now = mean_length(session->groom());
        QVERIFY2(now < 0.45 * was, qPrintable(QString("%1 -> %2").arg(was).arg(now)));
        session->undoStack()->undo();
        QTRY_VERIFY_WITH_TIMEOUT(!session->busy(), kTimeoutMs);
        QVERIFY(session->groom() == before);
    }

    void depthSculptingIsKeptAndUndoable() {
        auto* session = window_->session();
        const pelt::Image before = session->depth();
        const pelt::Groom hairs = session->groom();
        QSignalSpy rebuilt(session, &pelt::app::PaintSession::rebuilt);
        session->sculptDepth({QPointF(60, 80), QPointF(70, 80)}, 16.0f, pelt::app::PaintSession::Sculpt::Pull);
        QTRY_VERIFY_WITH_TIMEOUT(rebuilt.count() >= 1 && !session->busy(), kTimeoutMs);
        QVERIFY(session->document().depth_edits.rfind("data:image/x-exr;base64,", 0) == 0);
        const float raised = session->depth().at(65, 80) - before.at(65, 80);
        QVERIFY2(raised > 3.0f, qPrintable(QString::number(raised)));
        QCOMPARE(session->depth().at(200, 20), before.at(200, 20));
        session->undoStack()->undo();
        QTRY_VERIFY_WITH_TIMEOUT(!session->busy(), kTimeoutMs);
        QVERIFY(session->document().depth_edits.empty());
        QCOMPARE(session->depth().at(65, 80), before.at(65, 80));
        QVERIFY(session->groom() == hairs);
    }

    void manualLightsAreAddedAndDragged() {
        auto* session = window_->session();
        auto* lights = window_->lightsPanel();
        const std::size_t auto_lights = session->lights().lights.size();
        const pelt::Groom grown = session->groom();
        const auto serial = session->groomSerial();
        QSignalSpy rebuilt(session, &pelt::app::PaintSession::rebuilt);
        lights->addManualLight();
        QTRY_VERIFY_WITH_TIMEOUT(rebuilt.count() >= 1 && !session->busy(), kTimeoutMs);
        QCOMPARE(session->document().lights.manual.size(), std::size_t(1));
        QCOMPARE(session->lights().lights.size(), auto_lights + 1);  // "both": the photo's and the new one
        // Issue 31: the new light adds light on top of the photo's; the colours the fur takes
        // from the photo stay solved for the photo's lights (they do not darken), and the dock
        // says so.
        QVERIFY(session->lights().lights.back().added);
        QVERIFY(session->groom().root_colour == grown.root_colour && session->groom().tip_colour == grown.tip_colour);
        QCOMPARE(session->groomSerial(), serial);  // and no hair was grown again for it (the preview relit)
        auto* note = lights->findChild<QLabel*>("lightsNote");
        QVERIFY(note);
        QVERIFY2(note->text().contains("add light on top"), qPrintable(note->text()));
        // Drag its handle on the sphere to the upper right: the light turns there.
        auto* sphere = lights->sphere();
        lights->show();
        const QPointF from = sphere->pointOf(session->document().lights.manual[0].direction);
        const QPointF to = sphere->pointOf({0.6f, -0.6f, 0.53f});
        QTest::mousePress(sphere, Qt::LeftButton, {}, from.toPoint());
        QTest::mouseMove(sphere, ((from + to) / 2).toPoint());
        QTest::mouseMove(sphere, to.toPoint());
        QTest::mouseRelease(sphere, Qt::LeftButton, {}, to.toPoint());
        QTRY_VERIFY_WITH_TIMEOUT(rebuilt.count() >= 2 && !session->busy(), kTimeoutMs);
        const pelt::Vec3 d = session->document().lights.manual[0].direction;
        QVERIFY2(d.x > 0.45f && d.y < -0.45f && d.z > 0.3f, qPrintable(QString("%1 %2 %3").arg(d.x).arg(d.y).arg(d.z)));
        QCOMPARE(session->groomSerial(), serial);
        QVERIFY(session->lights().lights.back().direction.x > 0.45f);  // the preview's lights are the new ones
        // Both steps undo.
        session->undoStack()->undo();
        session->undoStack()->undo();
        QTRY_VERIFY_WITH_TIMEOUT(!session->busy(), kTimeoutMs);
        QVERIFY(session->document().lights.manual.empty());
        QCOMPARE(session->lights().lights.size(), auto_lights);

        // Every estimated light has a marker of its own (lights in front and behind at the same
        // image-plane direction do not fall on one spot), and the dock counts them.
        const pelt::LightRig rig = session->lights();
        for (std::size_t i = 0; i < rig.lights.size(); ++i)
            for (std::size_t j = i + 1; j < rig.lights.size(); ++j) {
                const auto& a = rig.lights[i].direction;
                const auto& b = rig.lights[j].direction;
                const QPointF pa = sphere->pointOf({a.x, a.y, a.z}), pb = sphere->pointOf({b.x, b.y, b.z});
                QVERIFY2(QLineF(pa, pb).length() > 4.0, qPrintable(QString("lights %1 and %2 share a marker").arg(i).arg(j)));
            }
        QVERIFY2(note->text().startsWith(QString("%1 lights estimated").arg(rig.lights.size())), qPrintable(note->text()));
        // Dragging an estimated light makes the lights the artist's own (Manual only, one step in
        // the history), and that one turns where it is dragged.
        const auto& first = rig.lights[0].direction;
        const QPointF grab = sphere->pointOf({first.x, first.y, first.z});
        const QPointF there = sphere->pointOf({-0.5f, 0.5f, 0.7f});
        const int steps = session->undoStack()->index();
        QTest::mousePress(sphere, Qt::LeftButton, {}, grab.toPoint());
        QTest::mouseMove(sphere, ((grab + there) / 2).toPoint());
        QTest::mouseMove(sphere, there.toPoint());
        QTest::mouseRelease(sphere, Qt::LeftButton, {}, there.toPoint());
        QTRY_VERIFY_WITH_TIMEOUT(!session->busy(), kTimeoutMs);
        QVERIFY(session->document().lights.mode == pelt::LightMode::Manual);
        QCOMPARE(session->document().lights.manual.size(), rig.lights.size());
        QCOMPARE(session->undoStack()->index(), steps + 2);  // made manual, then moved
        const pelt::Vec3 moved = session->document().lights.manual[0].direction;
        QVERIFY2(moved.x < -0.35f && moved.y > 0.35f, qPrintable(QString("%1 %2 %3").arg(moved.x).arg(moved.y).arg(moved.z)));
        QVERIFY2(note->text().contains("yours now"), qPrintable(note->text()));
        session->undoStack()->undo();
        session->undoStack()->undo();
        QTRY_VERIFY_WITH_TIMEOUT(!session->busy(), kTimeoutMs);
        QVERIFY(session->document().lights.mode == pelt::LightMode::Auto);
        QVERIFY(session->lights() == rig);
    }

    void depthChangesRegrowAndAreUndoable() {
        auto* session = window_->session();
        const pelt::DepthSettings before = session->document().depth;
        auto peak = [&] {
            const pelt::Image& d = session->depth();
            return *std::max_element(d.data(), d.data() + d.pixel_count());
        };
        const float peak_before = peak();
        const int undo_before = session->undoStack()->index();
        QSignalSpy rebuilt(session, &pelt::app::PaintSession::rebuilt);
        pelt::DepthSettings d = before;
        d.multiplier = before.multiplier * 2.0f + 0.1f;
        window_->depthPanel()->setSettings(d);
        QTRY_VERIFY_WITH_TIMEOUT(rebuilt.count() >= 1 && !session->busy(), kTimeoutMs);
        QCOMPARE(session->document().depth.multiplier, d.multiplier);
        QVERIFY(peak() > peak_before * 1.5f);
        QCOMPARE(session->undoStack()->index(), undo_before + 1);
        session->undoStack()->undo();
        QTRY_VERIFY_WITH_TIMEOUT(rebuilt.count() >= 2 && !session->busy(), kTimeoutMs);
        QCOMPARE(session->document().depth.multiplier, before.multiplier);
        QCOMPARE(window_->depthPanel()->settings().multiplier, before.multiplier);
        QCOMPARE(peak(), peak_before);
    }

    void renderFromThePanelEqualsTheCli() {
        // The session holds painted.pelt as saved (the depth change was undone).
        auto* panel = window_->renderPanel();
        const QString project = dir_.filePath("painted.pelt");
        panel->samples()->setValue(2);
        QSignalSpy finished(panel, &pelt::app::RenderPanel::finished);
        panel->start();
        QVERIFY(panel->running());
        QTRY_VERIFY_WITH_TIMEOUT(finished.count() == 1, kTimeoutMs);
        QVERIFY(window_->canvas()->showingRender());
        // Issue 31: the time it says is all the artist waited, the colour calibration included.
        {
            auto* status = panel->findChild<QLabel*>("renderStatus");
            QVERIFY(status);
            const QRegularExpressionMatch m = QRegularExpression(" in (\\d+\\.\\d) s").match(status->text());
            QVERIFY2(m.hasMatch(), qPrintable(status->text()));
            const pelt::RenderResult& r = panel->result();
            QVERIFY2(m.captured(1).toDouble() >= r.seconds + r.calibration_seconds - 0.06, qPrintable(status->text()));
            // (Here the strokes' colours are their own: nothing to calibrate, and it says none.)
            QCOMPARE(status->text().contains("colours matched to the photo"), r.calibration_passes > 0);
        }
        const QString mine = dir_.filePath("panel.exr"), theirs = dir_.filePath("cli.exr");
        QVERIFY(panel->exportExr(mine));
        QCOMPARE(QProcess::execute(PELT_CLI, {"render", project, "-o", theirs, "--spp", "2"}), 0);
        for (const char* channel : {"R", "G", "B", "A", "fur.A", "fur.G", "shadow.Y", "depth.Z"}) {
            const pelt::Image a = pelt::read_channel(mine.toStdString(), channel), b = pelt::read_channel(theirs.toStdString(), channel);
            QVERIFY(a.same_size(b));
            QVERIFY2(std::equal(a.data(), a.data() + a.value_count(), b.data()), channel);
        }
        // An edit (the depth change, redone) makes the render stale: back to the live preview.
        auto* session = window_->session();
        session->undoStack()->redo();
        QTRY_VERIFY_WITH_TIMEOUT(!session->busy() && !window_->canvas()->showingRender(), kTimeoutMs);
        QCOMPARE(panel->findChild<QProgressBar*>("renderProgress")->value(), 0);  // not full beside "changed"
        session->undoStack()->undo();
        QTRY_VERIFY_WITH_TIMEOUT(!session->busy(), kTimeoutMs);

        // Cancel stops a long render at once.
        panel->samples()->setValue(4096);
        QSignalSpy cancelled(panel, &pelt::app::RenderPanel::cancelled);
        panel->start();
        QTest::qWait(100);
        QElapsedTimer t;
        t.start();
        panel->cancel();
        QTRY_VERIFY_WITH_TIMEOUT(cancelled.count() == 1, 5000);
        QVERIFY2(t.elapsed() < 2000, qPrintable(QString::number(t.elapsed())));
        QVERIFY(!panel->running());
    }

    void failedSaveReportsAndKeepsTheFile() {
        auto* session = window_->session();
        // A document whose photo file goes missing before the save: the save fails, says why,
        // and the project already on disk stays as it was.
        const QString copy = dir_.filePath("copy.png");
        QVERIFY(QFile::copy(photoPath_, copy));
        QSignalSpy opened(session, &pelt::app::PaintSession::opened);
        QVERIFY(window_->openFile(copy));
        QTRY_VERIFY_WITH_TIMEOUT(opened.count() == 1, kTimeoutMs);
        const QString project = dir_.filePath("keep.pelt");
        QVERIFY(window_->saveProject(project));
        QFile f(project);
        QVERIFY(f.open(QIODevice::ReadOnly));
        const QByteArray before = f.readAll();
        f.close();
        QVERIFY(QFile::remove(copy));
        QSignalSpy errors(window_.get(), &MainWindow::errorOccurred);
        QVERIFY(!window_->saveProject(project));
        QCOMPARE(errors.count(), 1);
        QVERIFY(errors.first().first().toString().contains("copy.png"));
        QVERIFY(f.open(QIODevice::ReadOnly));
        QCOMPARE(f.readAll(), before);
        // A folder that does not exist.
        QVERIFY(!window_->saveProject(dir_.filePath("no/such/folder/x.pelt")));
        QCOMPARE(errors.count(), 2);
    }

    void smartMatteFindsTheObject() {
        // A bright disk on a dark, slightly noisy background.
        pelt::Image img(kW, kH, 4, 1.0f);
        for (int y = 0; y < kH; ++y)
            for (int x = 0; x < kW; ++x) {
                const bool disk = (x - 120) * (x - 120) + (y - 80) * (y - 80) < 40 * 40;
                const float n = 0.02f * float((x * 7 + y * 13) % 5);
                img.at(x, y, 0) = disk ? 0.8f : 0.05f + n;
                img.at(x, y, 1) = disk ? 0.5f : 0.06f + n;
                img.at(x, y, 2) = disk ? 0.2f : 0.1f + n;
            }
        const QString path = dir_.filePath("disk.png");
        pelt::write_png(path.toStdString(), img);
        auto* session = window_->session();
        QSignalSpy opened(session, &pelt::app::PaintSession::opened);
        QVERIFY(window_->openFile(path));
        QTRY_VERIFY_WITH_TIMEOUT(opened.count() == 1, kTimeoutMs);
        QSignalSpy done(session, &pelt::app::PaintSession::smartMatteDone);
        session->smartMatte(QRectF(70, 30, 100, 100));
        QTRY_VERIFY_WITH_TIMEOUT(done.count() == 1 && !session->busy(), kTimeoutMs);
        QVERIFY(done.first().first().toBool());
        const pelt::Document& doc = session->document();
        QVERIFY(!doc.layers[0].matte.empty());
        const pelt::Image m = pelt::read_document_matte(doc, "test", "matte", doc.layers[0].matte, kW, kH);
        double in = 0, out = 0;
        int nin = 0, nout = 0;
        for (int y = 0; y < kH; ++y)
            for (int x = 0; x < kW; ++x) {
                const int d2 = (x - 120) * (x - 120) + (y - 80) * (y - 80);
                if (d2 < 35 * 35) in += m.at(x, y), ++nin;
                else if (d2 > 45 * 45) out += m.at(x, y), ++nout;
            }
        QVERIFY2(in / nin > 0.95, qPrintable(QString::number(in / nin)));
        QVERIFY2(out / nout < 0.02, qPrintable(QString::number(out / nout)));
        session->undoStack()->undo();
        QTRY_VERIFY_WITH_TIMEOUT(!session->busy(), kTimeoutMs);
        QVERIFY(session->document().layers[0].matte.empty());
    }

    void activeLayerAndRenderSamplesComeBackOnReopen() {
        // Issue 13 section 5: the layer being painted on and the Render panel's samples are the
        // document's, saved with it and restored when it opens again.
        auto* session = window_->session();
        window_->layersPanel()->addLayer();
        QTRY_VERIFY_WITH_TIMEOUT(session->document().layers.size() == 2 && !session->busy(), kTimeoutMs);
        QCOMPARE(session->layer(), 1);  // the new layer; reopening would pick 0 without the record
        auto* samples = window_->renderPanel()->findChild<QSpinBox*>("renderSamples");
        QVERIFY(samples);
        samples->setValue(7);
        QCOMPARE(session->document().render.samples_per_pixel, 7);
        // Match the plate (issue 30): on in a new document, the document's, kept with it.
        auto* plate = window_->renderPanel()->findChild<QCheckBox*>("renderMatchPlate");
        QVERIFY(plate);
        QVERIFY(plate->isChecked());
        QVERIFY(session->document().render.match_plate);
        plate->setChecked(false);
        QVERIFY(!session->document().render.match_plate);
        // Adaptive sampling's noise threshold (issue 30): 0.35 in a new document, the document's,
        // kept with it; at 0 the box says every pixel takes the samples.
        auto* noise = window_->renderPanel()->findChild<QDoubleSpinBox*>("renderNoiseThreshold");
        QVERIFY(noise);
        QCOMPARE(noise->value(), 0.35);
        QCOMPARE(session->document().render.noise_threshold, 0.35f);
        noise->setValue(0.0);
        QVERIFY(noise->text().startsWith("Off"));
        noise->setValue(0.3);
        QCOMPARE(session->document().render.noise_threshold, 0.3f);
        if (!qEnvironmentVariableIsEmpty("PELT_LOOK_DIR"))
            window_->renderPanel()->grab().save(qEnvironmentVariable("PELT_LOOK_DIR") + "/render-panel.png");
        // The lights of one colour (issue 30): the same, in the Lights dock, one undo step.
        auto* shared = window_->lightsPanel()->findChild<QCheckBox*>("lightSharedColour");
        QVERIFY(shared);
        QVERIFY(shared->isChecked());
        QVERIFY(session->document().lights.auto_shared_colour);
        shared->setChecked(false);
        QVERIFY(!session->document().lights.auto_shared_colour);
        QCOMPARE(session->undoStack()->undoText(), QString("Lights of one colour"));
        if (!qEnvironmentVariableIsEmpty("PELT_LOOK_DIR"))  // a picture of the dock, to look at
            window_->lightsPanel()->grab().save(qEnvironmentVariable("PELT_LOOK_DIR") + "/lights-dock.png");
        const QString project = dir_.filePath("active.pelt");
        QVERIFY(window_->saveProject(project));
        samples->setValue(16);
        plate->setChecked(true);
        noise->setValue(0.35);
        shared->setChecked(true);
        session->setActiveLayer(0);
        QSignalSpy opened(session, &pelt::app::PaintSession::opened);
        QVERIFY(window_->openFile(project));
        QTRY_VERIFY_WITH_TIMEOUT(opened.count() == 1 && !session->busy(), kTimeoutMs);
        QCOMPARE(session->layer(), 1);
        QCOMPARE(session->document().active_layer, 1);
        QCOMPARE(samples->value(), 7);
        QVERIFY(!plate->isChecked());
        QVERIFY(!session->document().render.match_plate);
        QCOMPARE(noise->value(), 0.3);
        QCOMPARE(session->document().render.noise_threshold, 0.3f);
        QVERIFY(!shared->isChecked());
        QVERIFY(!session->document().lights.auto_shared_colour);
        QCOMPARE(window_->layersPanel()->list()->currentRow(), 0);  // the list is top first: row 0 is layer 1
    }

    void photoColouredStrokesWithoutAMatteMatchThePhoto() {
        // Issue 31 section 2: strokes painted on a photo with the app's defaults (the photo's
        // colour, no matte, the calm relief of a new photo) render with the figures of matte
        // layers: the baboon's two cheeks and the beard below its lip, painted with the mouse,
        // rendered from the panel, measured over the fur the render covers (its alpha > 0.9) as
        // test_cli_strands measures the same strokes from pelt-cli.
        auto* session = window_->session();
        auto* canvas = window_->canvas();
        const QString photo = QString(PELT_EXAMPLES) + "/animal_baboon.png";
        QSignalSpy opened(session, &pelt::app::PaintSession::opened);
        QVERIFY(window_->openFile(photo));
        QTRY_VERIFY_WITH_TIMEOUT(opened.count() == 1 && !session->busy(), kTimeoutMs);
        QVERIFY(session->document().depth == pelt::new_document_depth());
        QCOMPARE(session->brush().photo_colour, 1.0f);
        QVERIFY(session->document().layers[0].matte.empty());
        window_->viewTabs()->setCurrentWidget(canvas);
        canvas->fitToWindow();
        QApplication::processEvents();
        session->setBrushRadius(18.0f);
        pelt::HairParams brush = session->brush();
        brush.length = 25.0f;
        brush.density = 3.0f;
        session->setBrush(brush, "test brush");
        auto paint = [&](QPointF from, QPointF to) {
            QTest::mousePress(canvas, Qt::LeftButton, {}, canvas->toWidget(from).toPoint());
            for (int i = 1; i <= 16; ++i) {
                QTest::mouseMove(canvas, canvas->toWidget(from + (to - from) * (double(i) / 16.0)).toPoint());
                QTest::qWait(4);
            }
            QTest::mouseRelease(canvas, Qt::LeftButton, {}, canvas->toWidget(to).toPoint());
            QTRY_VERIFY_WITH_TIMEOUT(!session->busy(), kTimeoutMs);
        };
        paint({95, 250}, {95, 410});
        paint({425, 250}, {425, 410});
        paint({200, 468}, {312, 468});
        QVERIFY(session->groom().size() > 50000);
        auto* panel = window_->renderPanel();
        panel->samples()->setValue(8);
        QSignalSpy finished(panel, &pelt::app::RenderPanel::finished);
        panel->start();
        QTRY_VERIFY_WITH_TIMEOUT(finished.count() == 1, kTimeoutMs);
        const QString exr = dir_.filePath("baboon_strokes.exr");
        QVERIFY(panel->exportExr(exr));
        const pelt::Image composite = pelt::read_image(exr.toStdString());
        const pelt::Image alpha = pelt::read_channel(exr.toStdString(), "fur.A");
        pelt::Image fur(alpha.width(), alpha.height(), 1, 0.0f);
        for (int y = 0; y < alpha.height(); ++y)
            for (int x = 0; x < alpha.width(); ++x) fur.at(x, y) = alpha.at(x, y) > 0.9f ? 1.0f : 0.0f;
        pelt::FidelityOptions o;
        o.erode_px = 0;
        const pelt::FidelityStats st = pelt::fidelity(pelt::read_image(photo.toStdString()), composite, fur, o);
        const QString figures = QString("luminance %1, chromaticity %2, band %3, band colour shift %4, far changed %5, inside %6 px")
                                    .arg(st.luminance_ratio)
                                    .arg(st.chromaticity_delta)
                                    .arg(st.halo_luminance_ratio)
                                    .arg(st.halo_colour_shift)
                                    .arg(st.far_changed)
                                    .arg(st.inside_pixels);
        QVERIFY2(st.inside_pixels > 10000, qPrintable(figures));
        QVERIFY2(st.far_changed == 0.0, qPrintable(figures));
        QVERIFY2(st.luminance_ratio >= 0.95 && st.luminance_ratio <= 1.05, qPrintable(figures));
        QVERIFY2(st.chromaticity_delta <= 0.01, qPrintable(figures));
        QVERIFY2(st.halo_luminance_ratio >= 0.9, qPrintable(figures));
        QVERIFY2(st.halo_colour_shift <= 1.0, qPrintable(figures));
        qInfo("%s", qPrintable(figures));
    }

private:
    QTemporaryDir dir_;
    QString photoPath_;
    std::unique_ptr<MainWindow> window_;
};

QTEST_MAIN(PaintCanvasTest)
#include "test_paint_canvas.moc"
