// Live preview benchmark (the app's canvas, OpenGL 3.3): needs a display with OpenGL, e.g.
//
//   QT_QPA_PLATFORM=xcb xvfb-run -a -s "-screen 0 1920x1080x24" build/release/tests/bench/bench_preview
//
// 1. Latency from a pointer event to the frame that shows its hairs: a 300 px grow stroke of
//    radius 40 at density 2 over the cat at 1 megapixel, one move event every 8 ms (a fast hand);
//    for each event, the time until the first frame drawn from a growth that includes it.
// 2. Frame time with 100 k, 1 M and 5 M hairs in the canvas (fill layers), the canvas 1600 x 1000,
//    the photo fitted; each frame finished with glFinish (llvmpipe renders on the CPU). "median"
//    is a frame of an unchanged view (the photo and the cached fur layer); "full_redraw" one after
//    a zoom or pan, when every hair is drawn again; "moving" a frame while the view moves, when a
//    big groom is drawn as its reduced set.
// Prints one JSON object per measurement.
#include <QApplication>
#include <QElapsedTimer>
#include <QEventLoop>
#include <QOpenGLContext>
#include <QOpenGLFunctions>
#include <QTemporaryDir>
#include <QTimer>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <functional>
#include <vector>

#include <opencv2/imgproc.hpp>

#include "hair_canvas.hpp"
#include "paint_session.hpp"
#include "pelt/document_json.hpp"
#include "pelt/groom.hpp"
#include "pelt/image_io.hpp"

using namespace pelt;
using namespace pelt::app;

namespace {

void wait_for(const std::function<bool()>& done, int timeout_ms = 600000) {
    QElapsedTimer t;
    t.start();
    while (!done() && t.elapsed() < timeout_ms) QApplication::processEvents(QEventLoop::AllEvents, 5);
}

double percentile(std::vector<double> v, double p) {
    if (v.empty()) return 0;
    std::sort(v.begin(), v.end());
    return v[std::min(v.size() - 1, std::size_t(p * double(v.size() - 1) + 0.5))];
}

}  // namespace

int main(int argc, char** argv) {
    QApplication app(argc, argv);
    QTemporaryDir dir;
    // The cat at 1 MP, as in bench_render.
    Image src = read_image(std::string(PELT_EXAMPLES) + "/cat_chelsea.png");
    Image photo(1155, 866, 4);
    cv::Mat s(src.height(), src.width(), CV_32FC4, src.data()), d(866, 1155, CV_32FC4, photo.data());
    cv::resize(s, d, d.size(), 0, 0, cv::INTER_CUBIC);
    const std::string photo_path = (dir.path() + "/cat_1mp.png").toStdString();
    write_png(photo_path, photo);

    PaintSession session;
    HairCanvas canvas(&session);
    canvas.resize(1600, 1000);
    canvas.show();
    // Milliseconds from `action` to the first frame on screen (composed and swapped) after which
    // `shown` holds; -1 if none within a minute.
    auto until_on_screen = [&canvas](const std::function<void()>& action, const std::function<bool()>& shown) {
        double ms = -1;
        QElapsedTimer t;
        auto c = QObject::connect(&canvas, &QOpenGLWidget::frameSwapped, [&] {
            if (ms < 0 && shown()) ms = double(t.nsecsElapsed()) * 1e-6;
        });
        t.start();
        action();
        wait_for([&] { return ms >= 0; }, 60000);
        QObject::disconnect(c);
        return ms;
    };
    const char* gl = "unknown";
    QObject::connect(&canvas, &HairCanvas::frameDrawn, [&] {
        if (auto* c = QOpenGLContext::currentContext()) gl = reinterpret_cast<const char*>(c->functions()->glGetString(GL_RENDERER));
    });

    // 1. Latency.
    bool opened = false;
    QObject::connect(&session, &PaintSession::opened, [&] { opened = true; });
    QObject::connect(&session, &PaintSession::openFailed, [&](const QString& m) {
        std::fprintf(stderr, "bench_preview: %s\n", qPrintable(m));
        std::exit(1);
    });
    session.open(QString::fromStdString(photo_path));
    wait_for([&] { return opened; });
    session.brush().density = 2.0f;
    session.brush().photo_colour = 1.0f;
    std::vector<double> event_time;  // ms since the stroke began, per point
    std::vector<double> latency;
    std::size_t shown_points = 0;
    QElapsedTimer clock;
    QObject::connect(&session, &PaintSession::liveHairsChanged, [&] {
        if (std::getenv("BENCH_TRACE"))
            std::fprintf(stderr, "live %.1f ms: %zu points, %zu hairs\n", double(clock.nsecsElapsed()) * 1e-6, session.livePoints(),
                         session.liveHairs().size());
    });
    std::vector<double> on_screen;            // the same, until Qt has composed the window and swapped
    std::size_t drawn_from = 0, drawn_to = 0;  // the points of the frame waiting for its swap
    QObject::connect(&canvas, &QOpenGLWidget::frameSwapped, [&] {
        const double now = double(clock.nsecsElapsed()) * 1e-6;
        if (std::getenv("BENCH_TRACE")) std::fprintf(stderr, "swapped %.1f ms\n", now);
        for (std::size_t i = drawn_from; i < drawn_to && i < event_time.size(); ++i) on_screen.push_back(now - event_time[i]);
        drawn_from = drawn_to;
    });
    QObject::connect(&canvas, &HairCanvas::frameDrawn, [&] {
        if (std::getenv("BENCH_TRACE")) std::fprintf(stderr, "frame %.1f ms\n", double(clock.nsecsElapsed()) * 1e-6);
        const std::size_t n = session.livePoints();
        if (!session.stroking() || n <= shown_points) return;
        // The frame counts once the GL has drawn it (llvmpipe rasterizes on the CPU, later).
        if (auto* c = QOpenGLContext::currentContext()) c->functions()->glFinish();
        const double now = double(clock.nsecsElapsed()) * 1e-6;
        for (std::size_t i = shown_points; i < n && i < event_time.size(); ++i) latency.push_back(now - event_time[i]);
        drawn_from = shown_points;
        drawn_to = shown_points = n;
    });
    // Two strokes: 300 px with a 40 px brush, and 150 px with a 20 px brush; 4 px per event.
    for (auto [length, radius] : {std::pair{300.0, 40.0f}, std::pair{150.0, 20.0f}}) {
        event_time.clear();
        latency.clear();
        on_screen.clear();
        shown_points = drawn_from = drawn_to = 0;
        session.setBrushRadius(radius);
        const int moves = int(length / 4.0);
        const QPointF from(420, 430), to(420 + length, 430);
        clock.start();
        event_time.push_back(0.0);
        session.beginStroke(from, 1.0f);
        for (int i = 1; i <= moves; ++i) {
            const double due = 8.0 * i;
            while (double(clock.nsecsElapsed()) * 1e-6 < due) QApplication::processEvents(QEventLoop::AllEvents, 1);
            event_time.push_back(double(clock.nsecsElapsed()) * 1e-6);
            session.extendStroke(from + (to - from) * (double(i) / moves), 1.0f);
        }
        wait_for([&] { return shown_points >= event_time.size() && drawn_from >= drawn_to; }, 30000);
        const int stride = canvas.liveStride();
        session.endStroke();
        wait_for([&] { return !session.busy(); });
        std::printf("{\"measure\": \"pointer_to_preview_ms\", \"renderer\": \"%s\", \"stroke_px\": %.0f, \"radius\": %.0f,"
                    " \"density\": 2, \"hairs\": %zu, \"events\": %zu, \"median\": %.1f, \"p95\": %.1f, \"max\": %.1f,"
                     " \"on_screen_median\": %.1f, \"on_screen_p95\": %.1f, \"partial_frames\": %d, \"preview_stride\": %d}\n",
                    gl, length, double(radius), session.groom().size(), latency.size(), percentile(latency, 0.5),
                    percentile(latency, 0.95), percentile(latency, 1.0), percentile(on_screen, 0.5), percentile(on_screen, 0.95),
                    canvas.partialFrames(), stride);
        std::fflush(stdout);
        session.undoStack()->undo();
        wait_for([&] { return !session.busy(); });
        // The next stroke starts from an idle canvas: the undo's redraw is on screen.
        until_on_screen([&] { canvas.update(); }, [&] { return canvas.drawnHairs() == session.groom().size(); });
    }

    // 2. Frame time against the number of hairs.
    const std::string doc_path = (dir.path() + "/fill.json").toStdString();
    auto open_fill = [&](float density) {
        Document doc;
        doc.photo = photo_path;
        Layer fill;
        fill.mode = LayerMode::Fill;
        fill.defaults.length = 10.0f;
        fill.defaults.density = density;
        doc.layers.push_back(fill);
        save_document(doc, doc_path);
        opened = false;
        session.open(QString::fromStdString(doc_path));
        wait_for([&] { return opened; });
    };
    open_fill(0.01f);  // a probe: hairs per unit of density on this surface
    const double per_density = double(session.groom().size()) / 0.01;
    std::vector<double> sizes{0.1, 1.0, 5.0};
    if (argc > 1) sizes = {std::atof(argv[1])};  // one size only
    for (double millions : sizes) {
        open_fill(float(millions * 1e6 / per_density));
        canvas.drawFrameNow();  // the hairs built and uploaded
        std::vector<double> ms, full;
        for (int f = 0; f < 8; ++f) ms.push_back(canvas.drawFrameNow());
        for (int f = 0; f < 3; ++f) {
            canvas.invalidateFurCache();
            full.push_back(canvas.drawFrameNow());
        }
        const double upload = percentile(full, 0.5);
        std::vector<double> moving;  // frames while zooming or panning: the reduced set
        for (int f = 0; f < 15; ++f) {
            canvas.viewMoved();
            canvas.zoomBy(f % 2 ? 1.02 : 1.0 / 1.02, QPointF(800, 500));
            moving.push_back(canvas.drawFrameNow());
        }
        // The same, to the frame on screen: paintGL, then Qt composing the window and swapping.
        std::vector<double> moving_screen;
        for (int f = 0; f < 15; ++f) {
            moving_screen.push_back(until_on_screen(
                [&] {
                    canvas.viewMoved();
                    canvas.zoomBy(f % 2 ? 1.02 : 1.0 / 1.02, QPointF(800, 500));
                },
                [] { return true; }));
        }
        const double moving_ms = percentile(moving, 0.5);
        const double moving_screen_ms = percentile(moving_screen, 0.5);
        const double med = percentile(ms, 0.5);
        // A stroke painted over this groom: from the release to the frame on screen that shows it
        // committed (every one of its hairs).
        double commit_ms = 0, undo_ms = 0;
        {
            session.setBrushRadius(20.0f);
            session.brush().density = 2.0f;
            session.beginStroke(QPointF(400, 400), 1.0f);
            for (int i = 1; i <= 30; ++i) {
                session.extendStroke(QPointF(400 + 5 * i, 400), 1.0f);
                wait_for([&] { return !session.growing(); });
            }
            const std::size_t before = session.groom().size();
            // The first frame on screen with the committed stroke drawn whole; and after its undo,
            // the first without it.
            commit_ms = until_on_screen([&] { session.endStroke(); }, [&] {
                return session.groom().size() > before && canvas.drawnHairs() == session.groom().size();
            });
            undo_ms = until_on_screen([&] { session.undoStack()->undo(); },
                                      [&] { return session.groom().size() == before && canvas.drawnHairs() == before; });
        }
        std::printf("{\"measure\": \"frame_ms\", \"renderer\": \"%s\", \"hairs\": %zu, \"canvas\": \"1600x1000\", \"median\": %.1f,"
                    " \"fps\": %.1f, \"full_redraw_ms\": %.0f, \"full_redraw_fps\": %.2f, \"moving_ms\": %.0f, \"moving_fps\": %.1f,"
                    " \"moving_on_screen_ms\": %.0f, \"moving_on_screen_fps\": %.1f, \"stroke_commit_ms\": %.0f,"
                    " \"stroke_undo_ms\": %.0f}\n",
                    gl, session.groom().size(), med, 1000.0 / med, upload, 1000.0 / upload, moving_ms, 1000.0 / moving_ms,
                    moving_screen_ms, 1000.0 / moving_screen_ms, commit_ms, undo_ms);
        std::fflush(stdout);
    }
    return 0;
}
