// The main window driven as a user would, offscreen: open a photo, wait for its depth, move a
// slider, open a file that does not exist, export, drop a file. Any Qt warning fails the test.
#include <cmath>
#include <mutex>

#include <QMimeData>
#include <QComboBox>
#include <QDoubleSpinBox>
#include <QSet>
#include <QSignalSpy>
#include <QSlider>
#include <QTabWidget>
#include <QTemporaryDir>
#include <QUrl>
#include <QtTest>
#include <QPushButton>
#include <algorithm>
#include <fstream>
#include <filesystem>
#include <QTimer>
#include <QSettings>
#include <QListWidget>
#include <QDialog>
#include <QToolButton>
#include <QStatusBar>
#include <QElapsedTimer>
#include <QAction>
#include <QLabel>
#include <QLineEdit>
#include <QRegularExpression>
#include <nlohmann/json.hpp>

#include "qt_warnings.hpp"

#include "brush_panel.hpp"
#include "layers_panel.hpp"
#include "lights_panel.hpp"
#include "render_panel.hpp"
#include "depth_panel.hpp"
#include "image_view.hpp"
#include "orbit_view.hpp"
#include "paint_session.hpp"
#include "main_window.hpp"
#include "start_page.hpp"
#include <unistd.h>

#include "pelt/autosave.hpp"
#include "pelt/parameters.hpp"
#include "pelt/depth.hpp"
#include "pelt/image_io.hpp"
#include "pelt/project.hpp"
#include "qt_image.hpp"

using pelt::app::MainWindow;

namespace {
constexpr int kTimeoutMs = 30000;
constexpr int kW = 96, kH = 64;
constexpr int kDiskX = 60, kDiskY = 30, kDiskR = 14;

// The offscreen platform plugin (Qt 6.4) has no window manager to pass size limits to and says
// so whenever a window's minimum size is set: a limit of the test platform, not of the window.
bool platformLimitation(const QString& message) {
    return QGuiApplication::platformName() == QLatin1String("offscreen") &&
           message == QLatin1String("This plugin does not support propagateSizeHints()");
}


bool inDisk(int x, int y) { return (x - kDiskX) * (x - kDiskX) + (y - kDiskY) * (y - kDiskY) <= kDiskR * kDiskR; }

// A dim left-to-right gradient with a bright disk: the disk should come out raised.
pelt::Image syntheticPhoto(int w, int h) {
    pelt::Image img(w, h, 4, 1.0f);
    for (int y = 0; y < h; ++y)
        for (int x = 0; x < w; ++x) {
            const float v = inDisk(x, y) ? 0.8f : 0.04f + 0.12f * float(x) / float(w - 1);
            for (int c = 0; c < 3; ++c) img.at(x, y, c) = v;
        }
    return img;
}

int grey(const QImage& img, int x, int y) { return qGray(img.pixel(x, y)); }

// The event loop's longest wait while it runs: the longest gap between the ticks of a 5 ms timer
// (what an artist's input waits for), and when it ended (ms on `clock`, started with it).
struct LoopWatch {
    QElapsedTimer clock;
    QTimer tick;
    qint64 last = 0, longest = 0, longestAt = 0;
    LoopWatch() {
        tick.setInterval(5);
        QObject::connect(&tick, &QTimer::timeout, [this] {
            const qint64 now = clock.elapsed();
            if (now - last > longest) {
                longest = now - last;
                longestAt = now;
            }
            last = now;
        });
    }
    void start() {
        clock.start();
        last = 0;
        tick.start();
    }
    void restart() {  // from now on
        last = clock.elapsed();
        longest = 0;
    }
};
}  // namespace

class AppWindowTest : public QObject {
    Q_OBJECT

private slots:
    void initTestCase() {
        pelt::test::QtWarnings::install(platformLimitation);
        QVERIFY(dir_.isValid());
        photoPath_ = dir_.filePath("gradient_disk.png");
        pelt::write_png(photoPath_.toStdString(), syntheticPhoto(kW, kH));
        window_ = std::make_unique<MainWindow>();
        window_->setErrorDialogsEnabled(false);  // report through errorOccurred only
        window_->show();
        QVERIFY(QTest::qWaitForWindowExposed(window_.get()));
        PELT_FAIL_ON_QT_WARNINGS();
    }

    void cleanup() { PELT_FAIL_ON_QT_WARNINGS(); }

    void cleanupTestCase() {
        window_.reset();
        PELT_FAIL_ON_QT_WARNINGS();
        pelt::test::QtWarnings::uninstall();
    }

    void convertsLinearToSrgb() {
        pelt::Image rgba(2, 1, 4);
        float* p = rgba.data();
        for (int c = 0; c < 3; ++c) p[c] = 0.5f;  // linear 0.5 grey, opaque
        p[3] = 1.0f;
        for (int c = 0; c < 3; ++c) p[4 + c] = 0.25f;  // the same grey at half coverage, premultiplied
        p[7] = 0.5f;
        const QImage q = pelt::app::to_qimage(rgba);
        QCOMPARE(q.format(), QImage::Format_RGBA8888);
        QCOMPARE(q.size(), QSize(2, 1));
        const uchar* px = q.constScanLine(0);
        for (int c = 0; c < 3; ++c) {
            QVERIFY2(std::abs(px[c] - 188) <= 1, qPrintable(QString::number(px[c])));
            QVERIFY2(std::abs(px[4 + c] - 188) <= 1, qPrintable(QString::number(px[4 + c])));
        }
        QCOMPARE(int(px[3]), 255);
        QVERIFY(std::abs(px[7] - 128) <= 1);

        pelt::Image plane(1, 1, 1, 0.5f);  // a 1-channel plane is grey
        const QImage g = pelt::app::to_qimage(plane);
        QVERIFY(std::abs(qRed(g.pixel(0, 0)) - 188) <= 1);
        QCOMPARE(qAlpha(g.pixel(0, 0)), 255);
        QVERIFY(pelt::app::to_qimage(pelt::Image()).isNull());
    }

    void startsOnTheStartPage() {
        // Before anything is opened: what Pelt does, Open, the recent files and the examples.
        QCOMPARE(window_->centralView(), static_cast<QWidget*>(window_->startPage()));
        QVERIFY(window_->startPage()->findChild<QPushButton*>("startOpen"));
        QListWidget* examples = window_->startPage()->examplesList();
        QVERIFY(!pelt::app::StartPage::examplesFolder().isEmpty());  // the source tree's, in a build tree
        QVERIFY(examples->count() >= 3);                 // cat, dog, portrait, fur ball
        bool cat = false;
        for (int i = 0; i < examples->count(); ++i) {
            cat = cat || examples->item(i)->text() == "cat regroomed";
            QVERIFY(!examples->item(i)->icon().isNull());  // the project's thumbnail
        }
        QVERIFY(cat);
        // Issue 31: nothing to paint on yet, so nothing to paint, render or view with: the docks,
        // the Render button, the tools and the view keys are off until a file opens.
        for (QWidget* w : std::initializer_list<QWidget*>{window_->brushPanel(), window_->layersPanel(), window_->lightsPanel(),
                                                           window_->renderPanel(), window_->depthPanel()})
            QVERIFY2(!w->isEnabled(), qPrintable(w->metaObject()->className()));
        auto* render = window_->findChild<QPushButton*>("renderButton");
        QVERIFY(render && !render->isEnabled());
        auto* grow = window_->findChild<QAction*>("toolGrow");
        QVERIFY(grow && !grow->isEnabled());
        if (!qEnvironmentVariableIsEmpty("PELT_LOOK_DIR"))  // a picture of it, to look at
            window_->grab().save(qEnvironmentVariable("PELT_LOOK_DIR") + "/start-page.png");
    }

    void opensPhotoAndComputesDepth() {
        QSignalSpy depthSpy(window_.get(), &MainWindow::depthUpdated);
        QVERIFY(window_->openFile(photoPath_));
        QTRY_VERIFY_WITH_TIMEOUT(depthSpy.count() >= 1 && !window_->depthBusy(), kTimeoutMs);
        QCOMPARE(window_->centralView(), static_cast<QWidget*>(window_->viewTabs()));  // the start page gives way
        QVERIFY(window_->brushPanel()->isEnabled() && window_->renderPanel()->isEnabled());
        QVERIFY(window_->findChild<QAction*>("toolGrow")->isEnabled());
        QCOMPARE(window_->photoView()->image().size(), QSize(kW, kH));
        // One owner: the views show the depth the hairs grow on, estimated once, by the session.
        QVERIFY(window_->depth() == window_->session()->depth());
        QCOMPARE(window_->depthPanel()->settings().multiplier, window_->session()->document().depth.multiplier);

        const pelt::Image& depth = window_->depth();
        QCOMPARE(depth.width(), kW);
        QCOMPARE(depth.height(), kH);
        QVERIFY(depth.at(kDiskX, kDiskY) > depth.at(10, 10) + 1.0f);  // the bright disk is raised

        const QImage shaded = window_->shadedView()->image();
        QCOMPARE(shaded.size(), QSize(kW, kH));
        // The disk's rim is lit on the light's side and shadowed on the other: inside the disk
        // there are shades the flat background far from it does not have.
        const int background = grey(shaded, 8, 56);
        int maxDiff = 0;
        for (int y = 0; y < kH; ++y)
            for (int x = 0; x < kW; ++x)
                if (inDisk(x, y)) maxDiff = std::max(maxDiff, std::abs(grey(shaded, x, y) - background));
        QVERIFY2(maxDiff > 20, qPrintable(QString("max difference %1").arg(maxDiff)));
        QVERIFY(!window_->skewedView()->image().isNull());
    }

    // The skewed 3D view orbits with the mouse: a drag turns it (quick views while dragging, the
    // full one after the release), a double click brings back the starting view exactly.
    void orbitViewTurnsWithTheMouse() {
        auto* view = window_->skewedView();
        window_->viewTabs()->setCurrentWidget(view);
        QTRY_VERIFY_WITH_TIMEOUT(view->isVisible(), kTimeoutMs);
        const QImage start = view->image();
        QVERIFY(!start.isNull());
        const float yaw = view->yaw(), tilt = view->tilt();
        QSignalSpy rendered(view, &pelt::app::OrbitView::viewRendered);
        const QPoint c = view->rect().center();
        QTest::mousePress(view, Qt::LeftButton, {}, c);
        QTest::mouseMove(view, c + QPoint(30, 0));
        QTest::mouseMove(view, c + QPoint(60, 20));
        QTRY_VERIFY_WITH_TIMEOUT(rendered.count() >= 1, kTimeoutMs);
        QCOMPARE(rendered.first().at(0).toBool(), true);  // quick while dragging
        QVERIFY(std::abs(view->yaw() - (yaw + 60 * 0.35f)) < 0.01f);
        QVERIFY(std::abs(view->tilt() - (tilt + 20 * 0.35f)) < 0.01f);
        QTest::mouseRelease(view, Qt::LeftButton, {}, c + QPoint(60, 20));
        QTRY_VERIFY_WITH_TIMEOUT(!view->rendering() && rendered.last().at(0).toBool() == false, kTimeoutMs);
        QCOMPARE(view->image().size(), start.size());
        QVERIFY(view->image() != start);
        QTest::mouseDClick(view, Qt::LeftButton, {}, c);
        QTRY_VERIFY_WITH_TIMEOUT(!view->rendering() && view->yaw() == yaw && view->image() == start, kTimeoutMs);
        window_->viewTabs()->setCurrentIndex(0);
    }

    void sliderRecomputesDepth() {
        QSlider* slider = window_->depthPanel()->findChild<QSlider*>("multiplierSlider");
        QVERIFY(slider);
        const QImage before = window_->shadedView()->image();
        const pelt::Image depthBefore = window_->depth();
        QSignalSpy depthSpy(window_.get(), &MainWindow::depthUpdated);
        slider->setValue(slider->value() * 3);
        QVERIFY(window_->depthBusy());  // the UI thread returned at once; the worker computes
        QTRY_VERIFY_WITH_TIMEOUT(depthSpy.count() >= 1 && !window_->depthBusy(), kTimeoutMs);
        QVERIFY(window_->depth() != depthBefore);
        QVERIFY(window_->shadedView()->image() != before);
    }

    // A burst of changes (a slider drag) cancels the stale work; what is shown in the end is
    // exactly the depth for the last settings.
    void showsOnlyTheLatestResult() {
        QSlider* slider = window_->depthPanel()->findChild<QSlider*>("sigmaSpatialSlider");
        QVERIFY(slider);
        QSignalSpy depthSpy(window_.get(), &MainWindow::depthUpdated);
        for (int v = slider->value() + 10; v <= slider->maximum(); v += 10) slider->setValue(v);
        QTRY_VERIFY_WITH_TIMEOUT(depthSpy.count() >= 1 && !window_->depthBusy(), kTimeoutMs);
        QTest::qWait(50);  // nothing stale may arrive after the last result
        QCOMPARE(depthSpy.count(), 1);
        const pelt::DepthSettings s = window_->depthPanel()->settings();
        QVERIFY(s.sigma_spatial_pct > pelt::DepthSettings{}.sigma_spatial_pct);
        const pelt::Image expected = pelt::estimate_depth(pelt::read_image(photoPath_.toStdString()), nullptr, s).depth;
        QVERIFY(window_->depth() == expected);
    }

    void missingFileKeepsPhotoAndReportsError() {
        const QImage before = window_->photoView()->image();
        const pelt::Image depthBefore = window_->depth();
        QSignalSpy errorSpy(window_.get(), &MainWindow::errorOccurred);
        const QString missing = dir_.filePath("no_such_photo.png");
        QVERIFY(!window_->openFile(missing));
        QCOMPARE(errorSpy.count(), 1);
        const QString message = errorSpy.at(0).at(0).toString();
        QVERIFY2(message.contains("no_such_photo.png"), qPrintable(message));
        QCOMPARE(window_->photoView()->image(), before);
        QVERIFY(window_->depth() == depthBefore);
        QVERIFY(!window_->depthBusy());
    }

    // Issue 34: File > Export groom as USD writes the committed hairs as pelt-cli groom --usd does;
    // with nothing painted it says so and writes nothing.
    void exportsTheGroomAsUsd() {
        auto* session = window_->session();
        QTRY_VERIFY_WITH_TIMEOUT(!session->busy(), kTimeoutMs);
        const QString usd = dir_.filePath("out_groom.usda");
        QSignalSpy errorSpy(window_.get(), &MainWindow::errorOccurred);
        if (session->groom().size() == 0) {
            QVERIFY(!window_->exportGroomUsd(usd));
            QCOMPARE(errorSpy.count(), 1);
            QVERIFY(errorSpy.last().at(0).toString().contains("no hairs"));
            QVERIFY(!QFileInfo::exists(usd));
            const QPointF c(session->photo().width() / 2.0, session->photo().height() / 2.0);
            session->beginStroke(c, 1.0f);
            session->extendStroke(c + QPointF(20, 5), 1.0f);
            session->endStroke();
            QTRY_VERIFY_WITH_TIMEOUT(!session->busy(), kTimeoutMs);
        }
        const std::size_t hairs = session->groom().size();
        QVERIFY(hairs > 0);
        QVERIFY(window_->exportGroomUsd(usd));
        QFile f(usd);
        QVERIFY(f.open(QIODevice::ReadOnly));
        const QByteArray text = f.readAll();
        QVERIFY(text.startsWith("#usda 1.0"));
        QVERIFY(text.contains("def BasisCurves"));
        QVERIFY(text.contains("def Camera \"PhotoCamera\""));
        // One curve a hair: as many rootPixel entries as hairs (each an "(x, y)" pair).
        const int at = text.indexOf("primvars:pelt:rootPixel = [");
        QVERIFY(at > 0);
        const QByteArray roots = text.mid(at, text.indexOf(']', at) - at);
        QCOMPARE(std::size_t(roots.count('(')), hairs);
        const int before = errorSpy.count();
        QVERIFY(!window_->exportGroomUsd(dir_.filePath("no_such_dir/groom.usda")));
        QCOMPARE(errorSpy.count(), before + 1);
        QVERIFY(errorSpy.last().at(0).toString().contains("no_such_dir"));
    }

    void exportsDepthAndShaded() {
        const QString exr = dir_.filePath("out_depth.exr"), png = dir_.filePath("out_shaded.png");
        QVERIFY(window_->exportDepthExr(exr));
        QVERIFY(window_->exportShadedPng(png));
        const pelt::Image z = pelt::read_channel(exr.toStdString(), "Z");
        QVERIFY(z == window_->depth());  // float EXR: exact
        const pelt::Image shaded = pelt::read_image(png.toStdString());
        QCOMPARE(shaded.width(), kW);
        QCOMPARE(shaded.height(), kH);

        QSignalSpy errorSpy(window_.get(), &MainWindow::errorOccurred);
        QVERIFY(!window_->exportDepthExr(dir_.filePath("no_such_dir/depth.exr")));
        QCOMPARE(errorSpy.count(), 1);
    }

    // Issue 13 section 1: the depth tabs and Export depth show the depth the hairs grow on, with
    // the artist's depth edits (one owner: the session), not a second estimate without them.
    void depthViewsShowTheSculptedDepth() {
        QTRY_VERIFY_WITH_TIMEOUT(!window_->depthBusy(), kTimeoutMs);
        auto* session = window_->session();
        const pelt::Image before = window_->depth();
        const QImage shadedBefore = window_->shadedView()->image();
        QSignalSpy depthSpy(window_.get(), &MainWindow::depthUpdated);
        session->sculptDepth({QPointF(30, 30), QPointF(40, 30)}, 12.0f, pelt::app::PaintSession::Sculpt::Pull);
        QTRY_VERIFY_WITH_TIMEOUT(depthSpy.count() >= 1 && !window_->depthBusy(), kTimeoutMs);
        QVERIFY(window_->depth() == session->depth());
        const float raised = window_->depth().at(35, 30) - before.at(35, 30);
        QVERIFY2(raised > 2.0f, qPrintable(QString::number(raised)));  // a quarter of the radius at the centre
        QCOMPARE(window_->depth().at(kW - 3, kH - 3), before.at(kW - 3, kH - 3));
        QVERIFY(window_->shadedView()->image() != shadedBefore);
        const QString exr = dir_.filePath("sculpted_depth.exr");
        QVERIFY(window_->exportDepthExr(exr));
        QVERIFY(pelt::read_channel(exr.toStdString(), "Z") == session->depth());
        session->undoStack()->undo();  // the edit goes, and with it the raised relief
        QTRY_VERIFY_WITH_TIMEOUT(!window_->depthBusy() && window_->depth() == before, kTimeoutMs);
    }

    void droppedFileOpens() {
        const QString other = dir_.filePath("dropped.png");
        pelt::write_png(other.toStdString(), syntheticPhoto(80, 40));
        QMimeData mime;
        mime.setUrls({QUrl::fromLocalFile(other)});
        const QPointF at(window_->width() / 2.0, window_->height() / 2.0);
        QDragEnterEvent enter(at.toPoint(), Qt::CopyAction, &mime, Qt::LeftButton, Qt::NoModifier);
        QApplication::sendEvent(window_.get(), &enter);
        QVERIFY(enter.isAccepted());
        QSignalSpy depthSpy(window_.get(), &MainWindow::depthUpdated);
        QDropEvent drop(at, Qt::CopyAction, &mime, Qt::LeftButton, Qt::NoModifier);
        QApplication::sendEvent(window_.get(), &drop);
        QTRY_VERIFY_WITH_TIMEOUT(depthSpy.count() >= 1 && !window_->depthBusy(), kTimeoutMs);
        QCOMPARE(window_->photoView()->image().size(), QSize(80, 40));
        QCOMPARE(window_->shadedView()->image().size(), QSize(80, 40));
        QCOMPARE(window_->depth().width(), 80);
    }

    void showsThePhotosStrands() {
        // The Photo strands tab: the photo's orientation field, made when the tab is shown. The
        // test photo is a bright disk on a gradient: round its rim the strands run along the
        // circle, so the picture is bright there (coherent) and its hue turns with the angle.
        auto* strands = window_->findChild<pelt::app::ImageView*>("strandsView");
        QVERIFY(strands);
        window_->viewTabs()->setCurrentWidget(strands);
        QVERIFY(window_->openFile(photoPath_));  // the disk photo (a test before opened another)
        QTRY_VERIFY_WITH_TIMEOUT(window_->session()->photo().width() == kW && !strands->image().isNull() &&
                                     strands->image().size() == QSize(kW, kH),
                                 kTimeoutMs);
        const QImage im = strands->image();
        int bright = 0;
        QSet<int> hues;
        for (int y = 0; y < kH; ++y)
            for (int x = 0; x < kW; ++x) {
                const QColor c = im.pixelColor(x, y);
                if (c.value() > 128) {
                    ++bright;
                    hues.insert(c.hsvHue() / 30);
                }
            }
        QVERIFY2(bright > kW * kH / 50, qPrintable(QString::number(bright)));
        QVERIFY2(hues.size() >= 5, qPrintable(QString::number(hues.size())));  // many directions round the rim
        window_->viewTabs()->setCurrentWidget(window_->photoView());
    }

    // Issue 34: an OpenRaster file from another program (here a project under an .ora name, which
    // is one) opens as a new document on its merged image: one strokes layer, the photo embedded.
    void opensAnOpenRasterFileAsANewDocument() {
        pelt::Document doc;
        doc.base_dir = dir_.path().toStdString();
        doc.photo = "gradient_disk.png";
        pelt::Layer layer;
        layer.mode = pelt::LayerMode::Fill;
        layer.defaults.density = 0.2f;
        doc.layers.push_back(layer);
        const QString ora = dir_.filePath("from_krita.ora");
        pelt::save_project(doc, dir_.filePath("for_ora.pelt").toStdString());
        QFile::remove(ora);
        QVERIFY(QFile::copy(dir_.filePath("for_ora.pelt"), ora));
        QSignalSpy opened(window_->session(), &pelt::app::PaintSession::opened);
        QVERIFY(window_->openFile(ora));
        QTRY_VERIFY_WITH_TIMEOUT(opened.count() == 1 && !window_->session()->busy(), kTimeoutMs);
        QVERIFY(pelt::is_embedded_image(window_->session()->document().photo));
        const pelt::Document& opened_doc = window_->session()->document();
        QCOMPARE(opened_doc.layers.size(), std::size_t(1));
        QVERIFY(opened_doc.layers[0].mode == pelt::LayerMode::Strokes);
        QCOMPARE(window_->session()->photo().width(), kW);
        QCOMPARE(window_->session()->photo().height(), kH);
        QCOMPARE(window_->photoView()->image().size(), QSize(kW, kH));
        QTRY_VERIFY_WITH_TIMEOUT(!window_->depthBusy(), kTimeoutMs);
    }

    void opensProjectWithItsDepthSettings() {
        // A project: the Photo tab shows its merged picture (the photo with the fur), the depth
        // panel takes the project's depth settings and the depth is computed from its photo.
        pelt::Document doc;
        doc.base_dir = dir_.path().toStdString();
        doc.photo = "gradient_disk.png";
        doc.depth.multiplier = 0.31f;
        doc.depth.boundary_pct = 6.0f;  // no control of its own in the panel
        doc.depth.suppress_highlights = true;
        doc.depth.highlights.method = pelt::HighlightMethod::Colour;
        pelt::Layer layer;
        layer.mode = pelt::LayerMode::Fill;
        layer.defaults.density = 0.2f;
        doc.layers.push_back(layer);
        const QString project = dir_.filePath("work.pelt");
        pelt::save_project(doc, project.toStdString());
        QSignalSpy depthSpy(window_.get(), &MainWindow::depthUpdated);
        QVERIFY(window_->openFile(project));
        QTRY_VERIFY_WITH_TIMEOUT(depthSpy.count() >= 1 && !window_->depthBusy(), kTimeoutMs);
        QCOMPARE(window_->photoView()->image().size(), QSize(kW, kH));
        QCOMPARE(window_->depthPanel()->settings().multiplier, 0.31f);
        auto* method = window_->depthPanel()->findChild<QComboBox*>("highlightMethod");
        QVERIFY(method && method->isEnabled());
        QCOMPARE(method->currentIndex(), 1);
        // A slider moved in the panel changes its own field and keeps the ones it does not show.
        window_->depthPanel()->findChild<QDoubleSpinBox*>("multiplierSpin")->setValue(0.4);
        QCOMPARE(window_->session()->document().depth.multiplier, 0.4f);
        QCOMPARE(window_->session()->document().depth.boundary_pct, 6.0f);
        QVERIFY(window_->session()->document().depth.highlights.method == pelt::HighlightMethod::Colour);
        method->setCurrentIndex(0);
        QVERIFY(window_->session()->document().depth.highlights.method == pelt::HighlightMethod::Local);
        QTRY_VERIFY_WITH_TIMEOUT(!window_->depthBusy(), kTimeoutMs);
        QCOMPARE(window_->depth().width(), kW);
        QVERIFY(window_->windowTitle().startsWith("work.pelt"));

        // A broken project is refused with a message naming it; what was shown stays.
        const QString broken = dir_.filePath("broken.pelt");
        QFile f(broken);
        QVERIFY(f.open(QIODevice::WriteOnly));
        f.write("PK\x03\x04 not really a zip");
        f.close();
        QSignalSpy errorSpy(window_.get(), &MainWindow::errorOccurred);
        const QImage before = window_->photoView()->image();
        QVERIFY(window_->openFile(broken));  // read on the worker, which finds it broken
        QTRY_VERIFY_WITH_TIMEOUT(errorSpy.count() == 1 && !window_->session()->loading(), kTimeoutMs);
        QVERIFY(errorSpy.first().first().toString().contains("broken.pelt"));
        QCOMPARE(window_->photoView()->image(), before);
        QVERIFY(window_->windowTitle().startsWith("work.pelt"));
    }

    void brushRangesFollowThePhotosSize() {
        // Issue 13 section 3: on a bigger photo the length slider reaches further (a quarter of
        // sqrt(W x H) photo pixels, 200 at least), and the dock says the units.
        QTRY_VERIFY_WITH_TIMEOUT(!window_->session()->busy(), kTimeoutMs);  // the last test's document is in
        const QString big = dir_.filePath("big.png");
        pelt::write_png(big.toStdString(), syntheticPhoto(1600, 1200));
        QSignalSpy opened(window_->session(), &pelt::app::PaintSession::opened);
        QVERIFY(window_->openFile(big));
        QTRY_VERIFY_WITH_TIMEOUT(opened.count() == 1, kTimeoutMs);
        auto* length = window_->brushPanel()->findChild<QDoubleSpinBox*>("length");
        QVERIFY(length);
        QCOMPARE(length->maximum(), 346.0);  // round(0.25 x sqrt(1600 x 1200))
        QCOMPARE(length->suffix(), QString(" px"));
        auto* slider = window_->brushPanel()->findChild<QSlider*>("lengthSlider");
        QVERIFY(slider);
        slider->setValue(slider->maximum());
        QCOMPARE(length->value(), 346.0);
        QTRY_VERIFY_WITH_TIMEOUT(!window_->session()->busy(), kTimeoutMs);
    }

    // Issue 13 section 1: the brush dock is built from the one table of hair parameters: a row for
    // each slider parameter, its range and units from the table; the less used under "More".
    void brushDockFollowsTheParameterTable() {
        QTRY_VERIFY_WITH_TIMEOUT(!window_->session()->busy(), kTimeoutMs);
        auto* panel = window_->brushPanel();
        for (const pelt::Param<pelt::HairParams>& p : pelt::hair_parameters()) {
            if (!p.on_slider()) continue;
            const QString name = QString::fromStdString(pelt::parameter_control_name(p.key));
            auto* box = panel->findChild<QDoubleSpinBox*>(name);
            QVERIFY2(box, qPrintable(name));
            QCOMPARE(box->minimum(), p.slider_min);
            if (std::string_view(p.key) != "length") QCOMPARE(box->maximum(), p.slider_max);  // the length's follows the photo
            QCOMPARE(box->suffix().trimmed(), QString::fromLatin1(p.unit));
            QCOMPARE(box->isVisibleTo(panel), !p.advanced);
        }
        auto* more = panel->findChild<QToolButton*>("moreParameters");
        QVERIFY(more);
        more->click();
        auto* gravity = panel->findChild<QDoubleSpinBox*>("gravity");
        QVERIFY(gravity->isVisibleTo(panel));
        gravity->setValue(2.5);
        QCOMPARE(window_->session()->brush().gravity, 2.5f);  // the active layer's defaults, one undoable step
        window_->session()->undoStack()->undo();
        QCOMPARE(window_->session()->brush().gravity, pelt::HairParams{}.gravity);
        more->click();
        QTRY_VERIFY_WITH_TIMEOUT(!window_->session()->busy(), kTimeoutMs);
    }

    // Issue 13 section 3: on a big photo a stroke's growth never blocks the window: the status bar
    // says how far it is, Esc cancels it (nothing of it is committed), and a press meanwhile is
    // answered at once.
    void bigStrokeGrowsWithoutBlockingAndCancels() {
        auto* session = window_->session();
        QTRY_VERIFY_WITH_TIMEOUT(!session->busy(), kTimeoutMs);
        QCOMPARE(session->photo().width(), 1600);  // the big photo of brushRangesFollowThePhotosSize
        const std::size_t hairs = session->groom().size();
        const int steps = session->undoStack()->count();
        session->setBrushRadius(300.0f);
        session->brush().density = 8.0f;
        QSignalSpy notices(session, &pelt::app::PaintSession::notice);
        session->beginStroke(QPointF(500, 600), 1.0f);
        session->extendStroke(QPointF(1100, 600), 1.0f);
        QTRY_VERIFY_WITH_TIMEOUT(!session->growing(), kTimeoutMs);  // its body, while the brush moves
        session->endStroke();  // the whole stroke (about 5 M hairs, a second or so) grows again on a worker
        QVERIFY(session->growing());
        QElapsedTimer answered;
        answered.start();
        session->beginStroke(QPointF(300, 300), 1.0f);  // refused at once, with a notice
        QVERIFY2(answered.elapsed() < 200, qPrintable(QString::number(answered.elapsed())));
        QVERIFY(!session->stroking());
        QCOMPARE(notices.count(), 1);
        QVERIFY(notices.last().at(0).toString().contains("Still growing"));
        // Past 0.4 s the status bar says how far it is.
        QTRY_VERIFY_WITH_TIMEOUT(window_->statusBar()->currentMessage().contains("Growing the stroke"), 3000);
        auto* cancel = window_->findChild<QAction*>("cancelStroke");
        QVERIFY(cancel);
        QTRY_VERIFY_WITH_TIMEOUT(cancel->isEnabled(), 2000);
        QCOMPARE(cancel->shortcut(), QKeySequence(Qt::Key_Escape));
        cancel->trigger();
        QTRY_VERIFY_WITH_TIMEOUT(!session->busy(), kTimeoutMs);
        QCOMPARE(session->groom().size(), hairs);
        QCOMPARE(session->undoStack()->count(), steps);
        QCOMPARE(session->liveHairs().size(), std::size_t(0));
        session->brush() = session->document().layers[std::size_t(session->layer())].defaults;
    }

    // A stroke that would pass the document's hair budget says so before it grows, and grows
    // nothing: the document is as it was.
    void strokeOverTheHairBudgetIsRefused() {
        auto* session = window_->session();
        QTRY_VERIFY_WITH_TIMEOUT(!session->busy(), kTimeoutMs);
        const std::uint64_t budget = session->hairBudget();
        session->setHairBudget(session->groom().size() + 20000);
        session->setBrushRadius(60.0f);
        session->brush().density = 1.0f;
        QSignalSpy notices(session, &pelt::app::PaintSession::notice);
        QSignalSpy refused(session, &pelt::app::PaintSession::growthRefused);
        QSignalSpy errors(window_.get(), &MainWindow::errorOccurred);
        const std::size_t strokes = session->document().layers[std::size_t(session->layer())].strokes.size();
        session->beginStroke(QPointF(100, 600), 1.0f);
        QCOMPARE(notices.count(), 1);  // the warning comes with the press, before anything grows
        QVERIFY2(notices.first().at(0).toString().contains("will be refused"), qPrintable(notices.first().at(0).toString()));
        for (int x = 110; x <= 1500 && session->stroking(); x += 10) {
            session->extendStroke(QPointF(x, 600), 1.0f);
            QTest::qWait(5);
        }
        QTRY_VERIFY_WITH_TIMEOUT(refused.count() == 1, kTimeoutMs);
        QVERIFY2(refused.first().at(0).toString().contains("budget"), qPrintable(refused.first().at(0).toString()));
        QVERIFY(errors.count() >= 1);
        session->endStroke();  // the release of a refused stroke does nothing
        QTRY_VERIFY_WITH_TIMEOUT(!session->busy(), kTimeoutMs);
        QCOMPARE(session->document().layers[std::size_t(session->layer())].strokes.size(), strokes);
        QCOMPARE(session->liveHairs().size(), std::size_t(0));
        session->setHairBudget(budget);
        session->brush() = session->document().layers[std::size_t(session->layer())].defaults;
    }

    void offersEveryRecoverableSessionAtStartup() {
        // A crashed session's work, saved as a project or never saved, is offered again: the
        // autosaves are made here as a crashed run would leave them (no session holds their lock).
        QTRY_VERIFY_WITH_TIMEOUT(!window_->session()->busy(), kTimeoutMs);  // the last test's document is in
        const QString xdg = dir_.filePath("xdg-data");
        const QByteArray oldXdg = qgetenv("XDG_DATA_HOME");
        qputenv("XDG_DATA_HOME", xdg.toLocal8Bit());
        QVERIFY(MainWindow::autosaveFolder().startsWith(xdg));
        QVERIFY(QDir().mkpath(MainWindow::autosaveFolder()));
        auto document = [&](const std::string& name) { return fillDocument(name); };
        namespace fs = std::filesystem;
        const auto now = fs::file_time_type::clock::now();
        // 1. A photo never saved as a project: its autosave in the app's folder, a stale lock beside it.
        const std::string unsaved = (MainWindow::autosaveFolder() + "/gradient_disk.pelt").toStdString();
        pelt::save_project(document("never saved"), pelt::autosave_path_for(unsaved));
        { std::ofstream(pelt::lock_path_for(unsaved)) << "{\"pid\": 999999, \"host\": \"gone\"}"; }
        fs::last_write_time(pelt::autosave_path_for(unsaved), now - std::chrono::minutes(5));
        // 2. A saved project with a newer autosave, among the recent files.
        const QString project = dir_.filePath("crashed.pelt");
        pelt::save_project(document("as saved"), project.toStdString());
        pelt::save_project(document("autosaved edits"), pelt::autosave_path_for(project.toStdString()));
        fs::last_write_time(project.toStdString(), now - std::chrono::minutes(10));
        fs::last_write_time(pelt::autosave_path_for(project.toStdString()), now - std::chrono::minutes(1));
        QSettings settings;
        QStringList recent = settings.value("recentFiles").toStringList();
        recent.prepend(project);
        settings.setValue("recentFiles", recent);

        // Only this test's sessions (the recent files may name other runs' projects).
        const std::string mine = QFileInfo(dir_.path()).canonicalFilePath().toStdString();
        auto ours = [&] {
            std::vector<pelt::RecoverableSession> v;
            for (pelt::RecoverableSession& r : window_->recoverableSessions())
                if (r.project_path.rfind(mine, 0) == 0 || r.project_path.rfind(dir_.path().toStdString(), 0) == 0) v.push_back(std::move(r));
            return v;
        };
        std::vector<pelt::RecoverableSession> found = ours();
        QCOMPARE(found.size(), std::size_t(2));
        QCOMPARE(QString::fromStdString(found[0].project_path), QFileInfo(project).canonicalFilePath());  // newest first
        QVERIFY(found[0].offer.project_exists);
        QVERIFY(!found[1].offer.project_exists);
        QVERIFY(found[1].offer.crashed);

        // The startup dialog lists both with a thumbnail; "Not now" opens nothing.
        QTimer::singleShot(0, this, [&] {
            auto* dialog = window_->findChild<QDialog*>("recoveryDialog");
            QVERIFY(dialog);
            auto* list = dialog->findChild<QListWidget*>("recoveryList");
            QVERIFY(list);
            QVERIFY(list->count() >= 2);
            int project_row = -1, photo_row = -1;
            for (int i = 0; i < list->count(); ++i) {
                if (list->item(i)->text().contains("crashed.pelt")) project_row = i;
                if (list->item(i)->text().contains("gradient_disk (a photo never saved as a project)")) photo_row = i;
            }
            QVERIFY(project_row >= 0 && photo_row > project_row);  // newest first
            QVERIFY(!list->item(photo_row)->icon().isNull());
            dialog->reject();
        });
        const QString before = window_->session()->projectPath();
        window_->offerStartupRecovery();
        QCOMPARE(window_->session()->projectPath(), before);

        // The unsaved photo comes back as unsaved, modified work, autosaving where it did.
        QVERIFY(window_->recoverSession(found[1]));
        QTRY_VERIFY_WITH_TIMEOUT(window_->session()->hasDocument() && !window_->session()->busy() &&
                                     window_->session()->document().layers.size() == 1 &&
                                     window_->session()->document().layers[0].name == "never saved" && window_->session()->isModified(),
                                 kTimeoutMs);
        QVERIFY(window_->session()->projectPath().isEmpty());
        QVERIFY(window_->windowTitle().startsWith("gradient_disk"));
        // This session holds it now: it is not offered again while the window runs.
        QTRY_COMPARE_WITH_TIMEOUT(ours().size(), std::size_t(1), kTimeoutMs);

        // The project comes back with its autosaved edits, to be saved over the project.
        QVERIFY(window_->recoverSession(found[0]));
        QTRY_VERIFY_WITH_TIMEOUT(window_->session()->hasDocument() && !window_->session()->busy() &&
                                     window_->session()->projectPath() == project &&
                                     window_->session()->document().layers[0].name == "autosaved edits",
                                 kTimeoutMs);
        QVERIFY(window_->session()->isModified());

        // Discard drops an autosave and its stale lock.
        const std::string other = (MainWindow::autosaveFolder() + "/other.pelt").toStdString();
        pelt::save_project(document("other"), pelt::autosave_path_for(other));
        { std::ofstream(pelt::lock_path_for(other)) << "{}"; }
        found = ours();
        const auto it = std::find_if(found.begin(), found.end(), [&](const pelt::RecoverableSession& r) { return r.project_path == other; });
        QVERIFY(it != found.end());
        window_->discardSession(*it);
        QVERIFY(!fs::exists(pelt::autosave_path_for(other)));
        QVERIFY(!fs::exists(pelt::lock_path_for(other)));
        if (oldXdg.isEmpty()) qunsetenv("XDG_DATA_HOME");
        else qputenv("XDG_DATA_HOME", oldXdg);
    }

    void projectOpenElsewhereOpensReadOnly() {
        // Another session (here a lock this process holds, as a second Pelt would) has the project
        // open: the window says who, autosaves nothing beside it, and marks itself read-only.
        const pelt::Document doc = fillDocument("Fur");
        const QString project = dir_.filePath("shared.pelt");
        pelt::save_project(doc, project.toStdString());
        auto theirs = std::make_unique<pelt::SessionLock>(project.toStdString());
        QVERIFY(theirs->held());
        QVERIFY(window_->openFile(project));
        QTRY_VERIFY_WITH_TIMEOUT(window_->session()->projectPath() == project && !window_->session()->busy() &&
                                     !window_->readOnlyBy().isEmpty(),
                                 kTimeoutMs);
        QVERIFY2(window_->readOnlyBy().contains(QString("process %1").arg(::getpid())), qPrintable(window_->readOnlyBy()));
        QVERIFY(!window_->autosaving());
        QVERIFY2(window_->windowTitle().contains("(read-only)"), qPrintable(window_->windowTitle()));
        QVERIFY(std::filesystem::exists(pelt::lock_path_for(project.toStdString())));  // theirs, untouched
        // Saved elsewhere, the copy is this window's own: it takes that lock and autosaves.
        QVERIFY(window_->saveProject(dir_.filePath("mine.pelt")));
        QVERIFY(window_->readOnlyBy().isEmpty());
        QVERIFY(window_->autosaving());
        QVERIFY(!window_->windowTitle().contains("(read-only)"));
        theirs.reset();
        QVERIFY(!std::filesystem::exists(pelt::lock_path_for(project.toStdString())));
    }

    void saveRunsBesideTheWindow() {
        // Issue 31: saving a big project (here ~350 k hairs: its pictures are rendered, then the
        // zip written) never blocks the window. The event loop's longest wait (the gap between
        // the ticks of a 5 ms timer, what an artist's input waits for) stays short, an edit made
        // while it saves is kept (and leaves the document modified), a second save asked for
        // meanwhile runs after it with the edit, and the file reopens whole.
        const QString source = fillProject("big", 256, 192, 1.5f), target = dir_.filePath("big-saved.pelt");
        QVERIFY(window_->openFile(source));
        QTRY_VERIFY_WITH_TIMEOUT(window_->session()->projectPath() == source && !window_->session()->busy(), kTimeoutMs);
        pelt::app::PaintSession* s = window_->session();
        QVERIFY2(s->groom().size() > 60000, qPrintable(QString::number(s->groom().size())));

        LoopWatch loop;
        float progress = -1.0f;
        const auto watch = connect(s, &pelt::app::PaintSession::saveProgress, [&](float f) { progress = f; });
        loop.start();
        QElapsedTimer call;
        call.start();
        window_->startSaving(target);
        const qint64 startMs = call.elapsed();
        QVERIFY(s->saving());
        // An edit while it saves, and a second save of it.
        std::vector<pelt::Layer> layers = s->document().layers;
        layers[0].name = "Renamed while saving";
        s->editLayers(layers, 0, "Rename");
        // (The rename's own work, its hairs grown again and taken in, is not the save's: the
        // watch restarts once it is done.)
        QTRY_VERIFY_WITH_TIMEOUT(!s->busy(), kTimeoutMs);
        QVERIFY(s->saving());
        loop.restart();
        window_->startSaving(target);
        QVERIFY(s->saving());
        QTRY_VERIFY_WITH_TIMEOUT(!s->saving(), 4 * kTimeoutMs);
        loop.tick.stop();
        disconnect(watch);
        const qint64 total = loop.clock.elapsed();
        qInfo("save of %zu hairs: %lld ms in all, the call %lld ms, the window's longest wait %lld ms (ending at %lld ms)", s->groom().size(), total,
              startMs, loop.longest, loop.longestAt);
        QVERIFY2(total > 500, "the save must take long enough to show a freeze");
        QVERIFY2(startMs < 100, qPrintable(QString::number(startMs)));
        QVERIFY2(loop.longest < 100, qPrintable(QString("longest wait %1 ms").arg(loop.longest)));
        QVERIFY(progress > 0.5f);  // the status bar was told
        // The coalesced save held the edit: the document is clean and the file has the new name.
        QVERIFY(!s->isModified());
        QCOMPARE(s->projectPath(), target);
        const pelt::Document back = pelt::load_project(target.toStdString());
        QCOMPARE(QString::fromStdString(back.layers.at(0).name), QString("Renamed while saving"));
    }

    void saveOfTwoMillionHairsRunsBesideTheWindow() {
        // Issue 31: a save of a 2 M-hair project (the bench's watch): the window's longest wait
        // stays under 100 ms from the Ctrl+S to the file on disk; nothing of the hairs is copied on
        // the window's thread (they are grown again from the document on the save's worker).
        const QString source = fillProject("huge", 1024, 768, 2.5f, 4.0f), target = dir_.filePath("huge-saved.pelt");
        QElapsedTimer clock;
        clock.start();
        QSignalSpy depthShown(window_.get(), &MainWindow::depthUpdated);
        QVERIFY(window_->openFile(source));
        pelt::app::PaintSession* s = window_->session();
        QTRY_VERIFY_WITH_TIMEOUT(s->projectPath() == source && !s->busy(), 10 * kTimeoutMs);
        // Saved once the open has shown all it shows (its depth views drawn): the watch is the
        // save's. (With the views still on their worker, three busy threads on this machine's
        // two cores once kept the window waiting 125 ms, in a full run of the suite.)
        QTRY_VERIFY_WITH_TIMEOUT(depthShown.count() >= 1, 10 * kTimeoutMs);
        const qint64 opened = clock.elapsed();
        QVERIFY2(s->groom().size() > 2000000, qPrintable(QString::number(s->groom().size())));
        LoopWatch loop;
        loop.start();
        window_->startSaving(target);
        const qint64 startMs = loop.clock.elapsed();
        QTRY_VERIFY_WITH_TIMEOUT(!s->saving(), 20 * kTimeoutMs);
        loop.tick.stop();
        qInfo("%zu hairs: opened in %lld ms; saved in %lld ms, the call %lld ms, the window's longest wait %lld ms, ending %lld ms after the call",
              s->groom().size(), opened, loop.clock.elapsed(), startMs, loop.longest, loop.longestAt);
        QVERIFY2(startMs < 50, qPrintable(QString::number(startMs)));
        QVERIFY2(loop.longest < 100, qPrintable(QString("longest wait %1 ms").arg(loop.longest)));
        QVERIFY(!s->isModified());
        QVERIFY(QFileInfo(target).size() > 0);
    }

    void aLightAddedOnTopGrowsNoHairAgain() {
        // Issue 31: a light the artist adds over the photo's lights changes no colour the fur took
        // from the photo: the document takes it without growing its ~400 k hairs again (the redraw
        // took 3-6 s on the baboon when it did).
        const QString project = fillProject("light", 512, 384, 2.5f);
        QVERIFY(window_->openFile(project));
        pelt::app::PaintSession* s = window_->session();
        QTRY_VERIFY_WITH_TIMEOUT(s->projectPath() == project && !s->busy(), kTimeoutMs);
        QVERIFY(s->groom().size() > 300000);
        const auto serial = s->groomSerial();
        QSignalSpy rebuilt(s, &pelt::app::PaintSession::rebuilt);
        QElapsedTimer t;
        t.start();
        window_->lightsPanel()->addManualLight();
        QTRY_VERIFY_WITH_TIMEOUT(rebuilt.count() == 1 && !s->busy(), kTimeoutMs);
        const qint64 relit = t.elapsed();
        QCOMPARE(s->groomSerial(), serial);
        QVERIFY(s->lights().lights.back().added);
        // A change of the photo's own lights (their number) colours the fur anew: grown again.
        pelt::LightSettings l = s->document().lights;
        l.auto_count = 4;
        t.restart();
        s->setLightSettings(l, "Number of lights");
        QTRY_VERIFY_WITH_TIMEOUT(rebuilt.count() == 2 && !s->busy(), kTimeoutMs);
        qInfo("%zu hairs: a light added in %lld ms (no hair grown), the photo's lights changed in %lld ms", s->groom().size(), relit, t.elapsed());
        QVERIFY(s->groomSerial() != serial);
    }

    void depthLabelKeepsTheEstimatesTime() {
        // Issue 31: the status bar's "Depth 0.06 s" says how long the depth shown took; an edit
        // that keeps the depth (here the fur's density) does not lose it.
        QVERIFY(window_->openFile(photoPath_));
        QTRY_VERIFY_WITH_TIMEOUT(!window_->session()->busy() && !window_->depthBusy() && window_->depth().width() == kW, kTimeoutMs);
        auto* label = window_->findChild<QLabel*>("depthLabel");
        QVERIFY(label);
        const QRegularExpression timed("^Depth \\d+\\.\\d+ s");
        QVERIFY2(timed.match(label->text()).hasMatch(), qPrintable(label->text()));
        pelt::app::PaintSession* s = window_->session();
        QSignalSpy rebuilt(s, &pelt::app::PaintSession::rebuilt);
        std::vector<pelt::Layer> layers = s->document().layers;
        layers[0].defaults.density *= 0.5f;
        s->editLayers(layers, 0, "Density");
        QTRY_VERIFY_WITH_TIMEOUT(rebuilt.count() >= 1 && !s->busy() && !window_->depthBusy(), kTimeoutMs);
        QVERIFY2(timed.match(label->text()).hasMatch(), qPrintable(label->text()));
    }

    void brushRadiusIsKeptWithTheProject() {
        // Issue 31: the brush radius is the document's: saved with the project (no step in its
        // history), back when it opens; a value in the file that is no radius is passed over.
        const QString project = dir_.filePath("radius.pelt"), saved = dir_.filePath("radius-saved.pelt");
        pelt::save_project(fillDocument("fur"), project.toStdString());
        QVERIFY(window_->openFile(project));
        pelt::app::PaintSession* s = window_->session();
        QTRY_VERIFY_WITH_TIMEOUT(s->projectPath() == project && !s->busy(), kTimeoutMs);
        const float fresh = s->brushRadius();
        QVERIFY(fresh != 37.0f);
        s->setBrushRadius(37.0f);
        QVERIFY(!s->isModified());
        QVERIFY(window_->saveProject(saved));
        QVERIFY(window_->openFile(project));
        QTRY_VERIFY_WITH_TIMEOUT(s->projectPath() == project && !s->busy(), kTimeoutMs);
        QCOMPARE(s->brushRadius(), fresh);
        QVERIFY(window_->openFile(saved));
        QTRY_VERIFY_WITH_TIMEOUT(s->projectPath() == saved && !s->busy(), kTimeoutMs);
        QCOMPARE(s->brushRadius(), 37.0f);
        QCOMPARE(window_->brushPanel()->findChild<QDoubleSpinBox*>("brushRadius")->value(), 37.0);
        for (const nlohmann::json& bad : {nlohmann::json("huge"), nlohmann::json(-4.0), nlohmann::json(1e9), nlohmann::json::array()}) {
            pelt::Document d = fillDocument("fur");
            d.extra["app"] = {{"brush_radius", bad}};
            const QString odd = dir_.filePath("radius-odd.pelt");
            pelt::save_project(d, odd.toStdString());
            QSignalSpy errors(window_.get(), &MainWindow::errorOccurred);
            QVERIFY(window_->openFile(odd));
            QTRY_VERIFY_WITH_TIMEOUT(s->projectPath() == odd && !s->busy(), kTimeoutMs);
            QCOMPARE(s->brushRadius(), fresh);
            QCOMPARE(errors.count(), 0);
        }
    }

    void renamingALayerChangesNoHair() {
        // Issue 31: a layer renamed in the list (its editor, Enter) is one step in the history;
        // no hair is grown again, and the list's editor closes cleanly (no Qt warning).
        const QString project = dir_.filePath("rename.pelt");
        pelt::save_project(fillDocument("Fur"), project.toStdString());
        QVERIFY(window_->openFile(project));
        pelt::app::PaintSession* s = window_->session();
        QTRY_VERIFY_WITH_TIMEOUT(s->projectPath() == project && !s->busy(), kTimeoutMs);
        QVERIFY(s->groom().size() > 0);
        QSignalSpy groom(s, &pelt::app::PaintSession::groomChanged);
        auto* list = window_->layersPanel()->findChild<QListWidget*>("layerList");
        QVERIFY(list && list->count() == 1);
        list->editItem(list->item(0));
        QLineEdit* editor = nullptr;
        QTRY_VERIFY((editor = list->findChild<QLineEdit*>()) != nullptr && editor->isVisible());
        editor->selectAll();
        QTest::keyClicks(editor, "Cheek fur");
        QTest::keyClick(editor, Qt::Key_Return);
        QTRY_COMPARE(QString::fromStdString(s->document().layers.at(0).name), QString("Cheek fur"));
        QCOMPARE(list->item(0)->text(), QString("Cheek fur"));
        QVERIFY(!s->rebuilding());
        s->undoStack()->undo();
        QCOMPARE(QString::fromStdString(s->document().layers.at(0).name), QString("Fur"));
        QCOMPARE(list->item(0)->text(), QString("Fur"));
        QTest::qWait(50);
        QVERIFY(!s->rebuilding());
        QCOMPARE(groom.count(), 0);
    }

    void exportsStartBesideTheDocument() {
        // Issue 31: the render's export dialog starts beside the photo (or, once saved, the
        // project), named after it, not in whatever folder the app was started from.
        QVERIFY(window_->openFile(photoPath_));
        pelt::app::PaintSession* s = window_->session();
        QTRY_VERIFY_WITH_TIMEOUT(!s->busy() && s->projectPath().isEmpty() && s->sourcePath() == photoPath_, kTimeoutMs);
        QCOMPARE(window_->renderPanel()->exportSuggestion("png"), dir_.filePath("gradient_disk_render.png"));
        QVERIFY(window_->saveProject(dir_.filePath("export-here.pelt")));
        QCOMPARE(window_->renderPanel()->exportSuggestion("exr"), dir_.filePath("export-here_render.exr"));
    }

private:
    // NAME.pelt in the test's folder: one fill layer of `density` (and `length`, 0: the default)
    // over a W x H picture of the test photo's kind (NAME_disk.png); its path.
    QString fillProject(const QString& name, int w, int h, float density, float length = 0.0f) const {
        pelt::write_png(dir_.filePath(name + "_disk.png").toStdString(), syntheticPhoto(w, h));
        pelt::Document doc;
        doc.base_dir = dir_.path().toStdString();
        doc.photo = (name + "_disk.png").toStdString();
        pelt::Layer layer;
        layer.mode = pelt::LayerMode::Fill;
        layer.defaults.density = density;
        if (length > 0.0f) layer.defaults.length = length;
        doc.layers.push_back(layer);
        const QString path = dir_.filePath(name + ".pelt");
        pelt::save_project(doc, path.toStdString());
        return path;
    }

    // A document of one sparse fill layer over the test photo, in the test's folder.
    pelt::Document fillDocument(const std::string& name) const {
        pelt::Document doc;
        doc.base_dir = dir_.path().toStdString();
        doc.photo = "gradient_disk.png";
        pelt::Layer layer;
        layer.name = name;
        layer.mode = pelt::LayerMode::Fill;
        layer.defaults.density = 0.2f;
        doc.layers.push_back(layer);
        return doc;
    }

    QTemporaryDir dir_;
    QString photoPath_;
    std::unique_ptr<MainWindow> window_;
};

QTEST_MAIN(AppWindowTest)
#include "test_app_window.moc"
