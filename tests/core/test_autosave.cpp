// Autosave, session locks and crash recovery (pelt/autosave.hpp).
#include <catch2/catch.hpp>

#include <atomic>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <thread>

#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include "pelt/autosave.hpp"
#include "pelt/error.hpp"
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

TEST_CASE("A session lock is never followed through a planted link, FIFO or second name", "[autosave][hardening]") {
    TempDir dir;
    const std::string p = dir.path("cat.pelt");
    const std::string victim = dir.path("bashrc");
    std::ofstream(victim) << "export PATH=/usr/bin\n";
    auto victim_text = [&] {
        std::ifstream in(victim);
        return std::string(std::istreambuf_iterator<char>(in), {});
    };
    auto refusal = [&] {
        try {
            SessionLock l(p);
        } catch (const ProcessingError& e) {
            return std::string(e.what());
        }
        return std::string();
    };
    // A symbolic link (as unpacked from a tarball): refused, the file it names untouched, the
    // link left where it is for the artist to see.
    fs::create_symlink(victim, lock_path_for(p));
    std::string why = refusal();
    CHECK(why.find(lock_path_for(p)) != std::string::npos);
    CHECK(why.find("symbolic link") != std::string::npos);
    CHECK(victim_text() == "export PATH=/usr/bin\n");
    CHECK(fs::is_symlink(lock_path_for(p)));
    // Neither does recovery read through it, nor discarding remove anything.
    CHECK_FALSE(find_recovery(p).held_elsewhere);
    CHECK_THROWS_AS(discard_autosave(p), ProcessingError);
    CHECK(fs::is_symlink(lock_path_for(p)));
    fs::remove(lock_path_for(p));
    // A hard link: the same file under a second name.
    fs::create_hard_link(victim, lock_path_for(p));
    why = refusal();
    CHECK(why.find("2 names") != std::string::npos);
    CHECK(victim_text() == "export PATH=/usr/bin\n");
    fs::remove(lock_path_for(p));
    // A FIFO: refused at once, not waited on.
    REQUIRE(::mkfifo(lock_path_for(p).c_str(), 0644) == 0);
    CHECK(refusal().find("not a regular file") != std::string::npos);
    fs::remove(lock_path_for(p));
}

TEST_CASE("A session removes only its own lock file, and discarding takes the lock first", "[autosave][hardening]") {
    TempDir dir;
    const std::string p = dir.path("work.pelt");
    {
        SessionLock a(p);
        REQUIRE(a.held());
        // The name replaced under the running session (by hand, or another tool): a's release
        // must not remove the file that is there now.
        const std::string other = dir.path("other");
        std::ofstream(other) << "{}\n";
        fs::rename(other, lock_path_for(p));
    }
    CHECK(fs::exists(lock_path_for(p)));
    fs::remove(lock_path_for(p));

    // A running session's autosave is not discarded, nor its lock removed.
    const std::string autosave = autosave_path_for(p);
    std::ofstream(autosave) << "autosave";
    {
        SessionLock running(p);
        REQUIRE(running.held());
        CHECK_FALSE(discard_autosave(p));
        CHECK(fs::exists(autosave));
        CHECK(fs::exists(lock_path_for(p)));
    }
    // Once it has ended (or crashed), discarding removes the autosave and the stale lock.
    std::ofstream(lock_path_for(p)) << R"({"pid": 999999, "host": "studio-7"})" << "\n";
    CHECK(discard_autosave(p));
    CHECK_FALSE(fs::exists(autosave));
    CHECK_FALSE(fs::exists(lock_path_for(p)));
}

TEST_CASE("Another user's lock is reported with their name, never ignored", "[autosave][hardening]") {
    if (::geteuid() != 0) {
        WARN("not root: another user's session cannot be made here");
        return;
    }
    TempDir dir;
    const uid_t nobody = 65534;
    REQUIRE(::chmod(dir.path("").c_str(), 0777) == 0);
    const std::string p = dir.path("shared.pelt");
    // A session of user 65534 holds the lock while the parent (root) opens the project.
    int ready[2], done[2];
    REQUIRE(::pipe(ready) == 0);
    REQUIRE(::pipe(done) == 0);
    const pid_t child = ::fork();
    REQUIRE(child >= 0);
    if (child == 0) {
        char c = 0;
        if (::setgid(nobody) != 0 || ::setuid(nobody) != 0) ::_exit(2);
        try {
            SessionLock theirs(p);
            if (!theirs.held()) ::_exit(3);
            (void)!::write(ready[1], "r", 1);
            (void)!::read(done[0], &c, 1);
        } catch (...) {
            ::_exit(4);
        }
        ::_exit(0);
    }
    char c = 0;
    REQUIRE(::read(ready[0], &c, 1) == 1);
    {
        SessionLock mine(p);
        CHECK(mine.state() == LockState::HeldElsewhere);
        CHECK_FALSE(mine.held());
        CHECK(mine.previous_owner().pid == long(child));
        CHECK_FALSE(mine.previous_owner().user.empty());
        CHECK(mine.previous_owner().describe().find("process " + std::to_string(child)) != std::string::npos);
    }
    (void)!::write(done[1], "d", 1);
    int status = 0;
    ::waitpid(child, &status, 0);
    CHECK(WIFEXITED(status));
    CHECK(WEXITSTATUS(status) == 0);
    CHECK_FALSE(fs::exists(lock_path_for(p)));  // their clean end removed their lock

    // A crashed root session's lock in a sticky shared folder: user 65534 may neither write nor
    // replace it, so it stays theirs (NotOurs: the app opens read-only), and nothing is written.
    REQUIRE(::chmod(dir.path("").c_str(), 01777) == 0);
    std::ofstream(lock_path_for(p)) << R"({"pid": 999999, "host": "studio-7"})" << "\n";
    ::chmod(lock_path_for(p).c_str(), 0644);
    const pid_t second = ::fork();
    REQUIRE(second >= 0);
    if (second == 0) {
        if (::setgid(nobody) != 0 || ::setuid(nobody) != 0) ::_exit(2);
        try {
            SessionLock l(p);
            ::_exit(l.state() == LockState::NotOurs && !l.held() ? 0 : 5);
        } catch (...) {
            ::_exit(6);
        }
    }
    ::waitpid(second, &status, 0);
    CHECK(WIFEXITED(status));
    CHECK(WEXITSTATUS(status) == 0);
    std::ifstream in(lock_path_for(p));
    CHECK(std::string(std::istreambuf_iterator<char>(in), {}).find("studio-7") != std::string::npos);
}
