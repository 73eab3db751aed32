// Autosave, session locks and crash recovery (pelt/autosave.hpp).
#include <catch2/catch.hpp>

#include <atomic>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <thread>

#include "pelt/autosave.hpp"
#include "pelt/project.hpp"
#include "project_fixture.hpp"

using namespace pelt;
using namespace pelt::test;
namespace fs = std::filesystem;
using namespace std::chrono_literals;

namespace {
// Waits (up to 20 s, so a loaded CI machine cannot make it flaky) for `cond`.
template <class F>
bool eventually(F&& cond) {
    for (int i = 0; i < 2000; ++i) {
        if (cond()) return true;
        std::this_thread::sleep_for(10ms);
    }
    return cond();
}
}  // namespace

TEST_CASE("Autosave writes snapshots off the caller's thread and never touches the project") {
    TempDir dir;
    Document doc = make_project_document(dir);
    const std::string p = dir.path("work.pelt");
    save_project(doc, p);
    const Bytes before = read_bytes(p);

    const std::thread::id caller = std::this_thread::get_id();
    std::atomic<bool> on_caller{false};
    std::atomic<int> events{0};
    Autosaver saver(p, 30ms, [&](const AutosaveEvent& e) {
        if (std::this_thread::get_id() == caller) on_caller = true;
        if (e.ok) ++events;
    });
    CHECK(saver.path() == (dir.dir() / ".work.pelt.autosave.pelt").string());
    doc.layers[1].strokes.pop_back();
    saver.update(doc);
    // The caller goes on editing its own copy; the autosave holds the snapshot.
    doc.layers[1].strokes.clear();
    REQUIRE(eventually([&] { return events.load() >= 1; }));
    CHECK_FALSE(on_caller);
    const Document saved = load_project(saver.path());
    CHECK(saved.layers[1].strokes.size() == 1);
    CHECK(read_bytes(p) == before);
    // Nothing new: no more writes.
    const std::uint64_t n = saver.saves();
    std::this_thread::sleep_for(120ms);
    CHECK(saver.saves() == n);
    // save_now writes the newest snapshot at once.
    saver.update(doc);
    CHECK(saver.save_now());
    CHECK(load_project(saver.path()).layers[1].strokes.empty());
    // After a real save the autosave goes away.
    saver.discard();
    CHECK_FALSE(fs::exists(saver.path()));
}

TEST_CASE("A failing autosave reports the error and keeps the snapshot") {
    TempDir dir;
    Document doc = make_project_document(dir);
    const std::string p = dir.path("sub/work.pelt");  // the folder does not exist yet
    std::atomic<int> failures{0};
    Autosaver saver(p, 20ms, [&](const AutosaveEvent& e) {
        if (!e.ok) ++failures;
    });
    saver.update(doc);
    REQUIRE(eventually([&] { return failures.load() >= 1; }));
    CHECK_THAT(saver.last_error(), Catch::Contains("does not exist"));
    fs::create_directories(dir.path("sub"));
    REQUIRE(eventually([&] { return saver.saves() >= 1; }));
    CHECK(saver.last_error().empty());
    CHECK(load_project(saver.path()).layers.size() == 2);
}

TEST_CASE("A session lock tells a running session from a crashed one") {
    TempDir dir;
    const std::string p = dir.path("work.pelt");
    {
        SessionLock a(p);
        CHECK(a.state() == LockState::Acquired);
        CHECK(a.held());
        SessionLock b(p);  // a second window on the same project
        CHECK(b.state() == LockState::HeldElsewhere);
        CHECK_FALSE(b.held());
        CHECK(b.previous_owner().pid == long(::getpid()));
        CHECK_FALSE(b.previous_owner().started.empty());
    }
    CHECK_FALSE(fs::exists(lock_path_for(p)));  // a clean end removes the lock
    // A lock file whose owner is gone: the session crashed.
    std::ofstream(lock_path_for(p)) << R"({"pid": 999999, "host": "studio-7", "started": "2026-01-02T03:04:05Z"})" << "\n";
    SessionLock c(p);
    CHECK(c.state() == LockState::AcquiredAfterCrash);
    CHECK(c.previous_owner().host == "studio-7");
    CHECK(c.previous_owner().pid == 999999);
}

TEST_CASE("After a crash a newer autosave is offered for recovery") {
    TempDir dir;
    Document doc = make_project_document(dir);
    const std::string p = dir.path("work.pelt");
    save_project(doc, p);
    CHECK_FALSE(find_recovery(p).available);
    {
        auto lock = std::make_unique<SessionLock>(p);
        Autosaver saver(p, 1h);
        doc.layers[1].strokes.pop_back();
        saver.update(doc);
        REQUIRE(saver.save_now());
        // While the session runs, nothing is offered: the project is open elsewhere.
        const RecoveryOffer running = find_recovery(p);
        CHECK(running.held_elsewhere);
        CHECK_FALSE(running.available);
        // The session "crashes": its lock file stays but nobody holds it.
        const std::string text = [&] {
            std::ifstream in(lock_path_for(p));
            return std::string(std::istreambuf_iterator<char>(in), {});
        }();
        lock.reset();
        std::ofstream(lock_path_for(p)) << text;
    }
    const RecoveryOffer offer = find_recovery(p);
    CHECK(offer.available);
    CHECK(offer.crashed);
    CHECK(offer.owner.pid == long(::getpid()));
    const Document rec = recover_autosave(offer);
    CHECK(rec.layers[1].strokes.size() == 1);
    CHECK(load_project(p).layers[1].strokes.size() == 2);  // the project itself is as saved
    discard_autosave(p);
    CHECK_FALSE(find_recovery(p).available);
}
