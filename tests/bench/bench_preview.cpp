// Live preview benchmark (the app's canvas, OpenGL 3.3): needs a display with OpenGL, e.g.
//
//   QT_QPA_PLATFORM=xcb xvfb-run -a -s "-screen 0 1920x1080x24" build/release/tests/bench/bench_preview
//
// 1. Latency from a pointer event to the frame that shows its hairs: a 300 px grow stroke of
//    radius 40 at density 2 over the cat at 1 megapixel, one move event every 8 ms (a fast hand);
//    for each event, the time until the first frame drawn from a growth that includes it.
// 2. With 1, 5 and 20 M hairs in the canvas (fill layers on the same photo; `bench_preview M
//    RUNS` measures M million only, RUNS times, default 5), the canvas 1600 x 1000, the photo
//    fitted, each measure as [min, median, max] over the runs: the time from the groom grown to
//    the whole picture on screen (the upload built on a worker, then the tiles); a frame of an
//    unchanged view; every tile redrawn (as after a change of lights), to the picture and the
//    window's longest wait meanwhile; frames on screen while zooming by wheel steps of 10 % and
//    while panning 24 px a frame, and from the view resting to the picture; a stroke's release to
//    its hairs on screen, and its undo to the picture without it, each with the window's longest
//    wait (the longest gap between the ticks of a 5 ms timer: what an artist's input waits for);
//    and part 1's latency of the two strokes painted over that groom (each undone after).
// Prints one JSON object per measurement.
#include <QApplication>
#include <QElapsedTimer>
#include <QEventLoop>
#include <QOpenGLContext>
#include <QOpenGLFunctions>
#include <QTemporaryDir>
#include <QTimer>

#include <algorithm>
#include <cmath>
#include <string>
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
    // The cat at 1 MP, as in bench_render; or, with a third argument "24mp", at 6000 x 4000 with
    // the hair length `pelt-cli new` gives that size (1.5 % of sqrt(W H): 73.5 px; else 10 px).
    const bool big = argc > 3 && std::string(argv[3]) == "24mp";
    const int W = big ? 6000 : 1155, H = big ? 4000 : 866;
    const float length = big ? 0.015f * std::sqrt(float(W) * float(H)) : 10.0f;
    Image src = read_image(std::string(PELT_EXAMPLES) + "/cat_chelsea.png");
    Image photo(W, H, 4);
    cv::Mat s(src.height(), src.width(), CV_32FC4, src.data()), d(H, W, CV_32FC4, photo.data());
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

    std::vector<double> sizes{1.0, 5.0, 20.0};
    int runs = 5;
    if (argc > 1) sizes = {std::atof(argv[1])};  // one size only
    if (argc > 2) runs = std::max(1, std::atoi(argv[2]));
    // min / median / max of a measure over the runs, as JSON.
    auto stat = [](const char* name, std::vector<double> v) {
        std::sort(v.begin(), v.end());
        return QString("\"%1\": [%2, %3, %4]").arg(name).arg(v.front(), 0, 'f', 1).arg(percentile(v, 0.5), 0, 'f', 1).arg(v.back(), 0, 'f', 1);
    };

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
    // Two strokes: 300 px with a 40 px brush, and 150 px with a 20 px brush; 4 px per event; each
    // `runs` times (the medians' min / median / max in the summary line).
    // One stroke of `length` px with a brush of `radius`, its pointer events every 8 ms; prints its
    // figures and keeps its on-screen median and p95; then undoes it and waits for the canvas.
    std::vector<double> screen40, screen20, p95_40, p95_20;
    auto latency_stroke = [&](double length, float radius) {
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
        (radius > 30 ? screen40 : screen20).push_back(percentile(on_screen, 0.5));
        (radius > 30 ? p95_40 : p95_20).push_back(percentile(on_screen, 0.95));
        session.undoStack()->undo();
        wait_for([&] { return !session.busy(); });
        // The next stroke starts from an idle canvas: the undo's redraw is on screen.
        until_on_screen([&] { canvas.update(); }, [&] { return canvas.settled() && canvas.drawnHairs() == session.groom().size(); });
    };
    auto latency_summary = [&](std::size_t hairs) {
        std::printf("{\"measure\": \"pointer_to_preview_on_screen_ms\", \"hairs\": %zu, \"runs\": %d, %s, %s, %s, %s}\n", hairs, runs,
                    qPrintable(stat("radius_20_median", screen20)), qPrintable(stat("radius_20_p95", p95_20)),
                    qPrintable(stat("radius_40_median", screen40)), qPrintable(stat("radius_40_p95", p95_40)));
        std::fflush(stdout);
        screen40.clear(), screen20.clear(), p95_40.clear(), p95_20.clear();
    };
    for (int run = 0; run < (big ? 0 : 2 * runs); ++run) {
        if (run % 2 == 0) latency_stroke(300.0, 40.0f);
        else latency_stroke(150.0, 20.0f);
    }
    if (!big) latency_summary(0);

    // 2. Frame time against the number of hairs.
    const std::string doc_path = (dir.path() + "/fill.json").toStdString();
    auto open_fill = [&](float density) {
        Document doc;
        doc.photo = photo_path;
        Layer fill;
        fill.mode = LayerMode::Fill;
        fill.defaults.length = length;
        fill.defaults.density = density;
        doc.layers.push_back(fill);
        save_document(doc, doc_path);
        opened = false;
        session.open(QString::fromStdString(doc_path));
        wait_for([&] { return opened; });
    };
    open_fill(0.01f);  // a probe: hairs per unit of density on this surface
    wait_for([&] { return canvas.settled(); });
    const double per_density = double(session.groom().size()) / 0.01;
    // Frames until every visible tile is drawn: (the time, the window's longest wait, the frames).
    struct Settle {
        double ms = 0, longest = 0;
        int frames = 0;
    };
    auto settle = [&](const std::function<void()>& action) {
        Settle r;
        QElapsedTimer t, frame;
        double last = 0;
        bool done = false;
        // The window's longest wait: the longest gap between the ticks of a 5 ms timer, which the
        // event loop serves between frames and between the tiles' steps (what an artist's input
        // would wait for). Frames alone no longer tell: at rest the tiles are drawn between frames.
        QTimer tick;
        tick.setInterval(5);
        QObject::connect(&tick, &QTimer::timeout, [&] {
            const double now = double(t.nsecsElapsed()) * 1e-6;
            r.longest = std::max(r.longest, now - last);
            last = now;
        });
        auto c = QObject::connect(&canvas, &QOpenGLWidget::frameSwapped, [&] {
            const double now = double(t.nsecsElapsed()) * 1e-6;
            r.frames++;
            if (!done && canvas.settled() && !session.busy()) {
                done = true;
                r.ms = now;
            }
        });
        t.start();
        tick.start();
        action();
        canvas.update();
        wait_for([&] { return done; }, 600000);
        tick.stop();
        QObject::disconnect(c);
        return r;
    };
    for (double millions : sizes) {
        // Opening: from the groom grown to the whole picture on screen (the upload a slice a frame).
        Settle open;
        {
            Document doc;
            doc.photo = photo_path;
            Layer fill;
            fill.mode = LayerMode::Fill;
            fill.defaults.length = length;
            fill.defaults.density = float(millions * 1e6 / per_density);
            doc.layers.push_back(fill);
            save_document(doc, doc_path);
            opened = false;
            session.open(QString::fromStdString(doc_path));
            wait_for([&] { return opened; });
            open = settle([] {});
        }
        std::vector<double> rest, redraw, redrawLongest, zoomFrame, zoomSettle, panFrame, panSettle, commit, commitLongest, undo, undoLongest;
        for (int run = 0; run < runs; ++run) {
            canvas.fitToWindow();
            settle([] {});
            std::vector<double> ms;
            for (int f = 0; f < 8; ++f) ms.push_back(canvas.drawFrameNow());
            rest.push_back(percentile(ms, 0.5));
            // Every tile out of date (a change of lights): drawn again, progressively.
            const Settle all = settle([&] { canvas.invalidateFurCache(); });
            redraw.push_back(all.ms);
            redrawLongest.push_back(all.longest);
            // Zooming in by wheel steps of 10 %, one every frame on screen, then resting.
            std::vector<double> frames;
            for (int f = 0; f < 12; ++f)
                frames.push_back(until_on_screen([&] { canvas.zoomBy(1.1, QPointF(800, 500)); }, [] { return true; }));
            zoomFrame.push_back(percentile(frames, 0.5));
            zoomSettle.push_back(settle([] {}).ms);
            // Panning by 24 px a frame.
            frames.clear();
            for (int f = 0; f < 12; ++f) frames.push_back(until_on_screen([&] { canvas.panBy(QPointF(-24, -10)); }, [] { return true; }));
            panFrame.push_back(percentile(frames, 0.5));
            panSettle.push_back(settle([] {}).ms);
            canvas.fitToWindow();
            settle([] {});
            // A stroke painted over this groom: from the release to its hairs all on screen; and
            // from its undo to the frame without it.
            session.setBrushRadius(20.0f);
            session.brush().density = 2.0f;
            session.beginStroke(QPointF(400, 400), 1.0f);
            for (int i = 1; i <= 30; ++i) {
                session.extendStroke(QPointF(400 + 5 * i, 400), 1.0f);
                wait_for([&] { return !session.growing(); });
            }
            const std::size_t before = session.groom().size();
            const Settle c = settle([&] { session.endStroke(); });
            commit.push_back(c.ms);
            commitLongest.push_back(c.longest);
            if (session.groom().size() <= before) std::fprintf(stderr, "bench_preview: the stroke did not commit\n");
            const Settle u = settle([&] { session.undoStack()->undo(); });
            undo.push_back(u.ms);
            undoLongest.push_back(u.longest);
            if (session.groom().size() != before) std::fprintf(stderr, "bench_preview: the undo left %zu hairs\n", session.groom().size());
            // Pointer to preview while painting over this groom: part 1's two strokes, each undone.
            latency_stroke(300.0, 40.0f);
            latency_stroke(150.0, 20.0f);
        }
        latency_summary(session.groom().size());
        const QString line = QString("{\"measure\": \"frame_ms\", \"renderer\": \"%1\", \"hairs\": %2, \"photo\": \"%18x%19\", \"canvas\": \"1600x1000\", \"runs\": %3,"
                                     " \"tiles\": %4, \"open_to_picture_ms\": %5, \"open_longest_wait_ms\": %6, %7, %8, %9, %10, %11, %12, %13,"
                                     " %14, %15, %16, %17}")
                                 .arg(gl)
                                 .arg(session.groom().size())
                                 .arg(runs)
                                 .arg(canvas.tileRedraws())
                                 .arg(open.ms, 0, 'f', 0)
                                 .arg(open.longest, 0, 'f', 0)
                                 .arg(stat("at_rest_ms", rest), stat("redraw_all_ms", redraw), stat("redraw_all_longest_wait_ms", redrawLongest),
                                      stat("zoom_frame_ms", zoomFrame), stat("zoom_rest_to_picture_ms", zoomSettle), stat("pan_frame_ms", panFrame),
                                      stat("pan_rest_to_picture_ms", panSettle))
                                 .arg(stat("stroke_commit_ms", commit), stat("stroke_commit_longest_wait_ms", commitLongest), stat("stroke_undo_ms", undo),
                                      stat("stroke_undo_longest_wait_ms", undoLongest))
                                 .arg(W)
                                 .arg(H);
        std::printf("%s\n", qPrintable(line));
        std::fflush(stdout);
    }
    return 0;
}
