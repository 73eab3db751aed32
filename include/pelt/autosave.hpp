// Autosave and crash recovery for project files (the app's side of "saving never destroys work").
//
// Beside a project DIR/NAME.pelt live, while it is open:
//   DIR/.NAME.pelt.lock           who has it open (pid, host, start time), flock()ed while alive
//   DIR/.NAME.pelt.autosave.pelt  the latest autosave: a complete project file
// A session that ends normally removes both. A lock file nobody holds means the session that
// wrote it crashed; a newer autosave is then offered for recovery when the project is opened.
//
// The lock file is never followed: it is opened with O_NOFOLLOW, created with O_EXCL, must be a
// regular file with one name (a planted symbolic or hard link to someone's .bashrc is refused, not
// written through), and is removed only while it is still the file this session locked. Taking,
// replacing and removing it run under an flock() of the project's folder, so two sessions (of any
// users) never both take it, and a discard never removes a lock another session has just taken.
#pragma once

#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <sys/types.h>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "pelt/document.hpp"
#include "pelt/image.hpp"

namespace pelt {

std::string autosave_path_for(const std::string& project_path);
std::string lock_path_for(const std::string& project_path);

// Who holds (or held) a project's lock.
struct LockOwner {
    long pid = 0;
    std::string host;
    std::string started;  // ISO 8601, UTC
    std::string user;     // the lock file's owner (the user whose session wrote it)
    // "bob (process 123 on studio-4)", for messages.
    std::string describe() const;
};

enum class LockState {
    Acquired,            // nobody had it
    AcquiredAfterCrash,  // a lock file was there but its session is gone: it crashed
    HeldElsewhere,       // another running session (this process or another, this user or another) has it open
    NotOurs,             // a crashed session of another user left it, and this user may not replace it
};

// The project's session lock. Taken on construction, released (and the lock file removed) on
// destruction or release(). The kernel drops a flock() when its process dies, which is how a
// crashed session is told from a running one. Throws ProcessingError naming the lock file when it
// is a link or not a regular file, or cannot be made; HeldElsewhere and NotOurs are states, for
// the caller to open the project read-only.
class SessionLock {
public:
    explicit SessionLock(const std::string& project_path);
    ~SessionLock();
    SessionLock(const SessionLock&) = delete;
    SessionLock& operator=(const SessionLock&) = delete;

    LockState state() const { return state_; }
    bool held() const { return fd_ >= 0; }
    // HeldElsewhere: the running owner; AcquiredAfterCrash: the session that crashed.
    const LockOwner& previous_owner() const { return previous_; }
    void release();

private:
    std::string path_;
    int fd_ = -1;
    dev_t dev_ = 0;
    ino_t ino_ = 0;
    LockState state_ = LockState::Acquired;
    LockOwner previous_;
};

struct AutosaveEvent {
    bool ok = false;
    std::string error;        // when !ok: what went wrong (the project itself is never touched)
    std::uint64_t generation = 0;
};

// Writes snapshots of a document to the project's autosave file at an interval, on its own
// thread. The caller hands over copies (update); the newest is written at the next tick, if it
// changed since the last write. Failures are reported, never thrown at the caller.
class Autosaver {
public:
    Autosaver(const std::string& project_path, std::chrono::milliseconds interval,
              std::function<void(const AutosaveEvent&)> on_event = {});
    ~Autosaver();  // finishes a write in progress; leaves the autosave file in place
    Autosaver(const Autosaver&) = delete;
    Autosaver& operator=(const Autosaver&) = delete;

    // A snapshot of the document (and optionally its layer pictures, see ProjectSaveOptions).
    void update(Document snapshot, std::vector<Image> layer_pictures = {});
    // Writes the pending snapshot now, on the caller's thread (before quitting, say); returns
    // whether the newest snapshot is on disk.
    bool save_now();
    // The document was saved for real: drops the pending snapshot and removes the autosave file.
    void discard();

    const std::string& path() const { return autosave_; }
    std::uint64_t saves() const;
    std::string last_error() const;

private:
    void run();
    bool write_pending(std::unique_lock<std::mutex>& lock);

    std::string autosave_;
    std::chrono::milliseconds interval_;
    std::function<void(const AutosaveEvent&)> on_event_;
    mutable std::mutex m_;
    std::condition_variable cv_, done_cv_;
    std::optional<Document> pending_;
    std::vector<Image> pending_pictures_;
    std::uint64_t generation_ = 0, written_generation_ = 0, saves_ = 0;
    bool writing_ = false, stop_ = false;
    std::string last_error_;
    std::thread worker_;
};

// What find_recovery found for a project about to be opened.
struct RecoveryOffer {
    bool available = false;        // an autosave newer than the project, from a session that is gone
    bool crashed = false;          // a stale lock file says the session crashed
    bool held_elsewhere = false;   // a running session has the project open (nothing is offered)
    std::string autosave_path;
    bool project_exists = false;
    std::filesystem::file_time_type autosave_time{}, project_time{};
    LockOwner owner;               // the crashed or running session
};

RecoveryOffer find_recovery(const std::string& project_path);
// The autosaved document (images resolved beside the project). Throws like load_project.
Document recover_autosave(const RecoveryOffer& offer);
// Removes the autosave (the user declined recovery, or saved), and a lock file its crashed session
// left. It takes the project's lock first and removes nothing while another session holds it:
// returns false then (the autosave is that session's).
bool discard_autosave(const std::string& project_path);

// A session an earlier run left behind with work to recover.
struct RecoverableSession {
    // The project the autosave stands for; for a photo never saved as a project, its name in the
    // app's autosave folder (no file is there: offer.project_exists is false).
    std::string project_path;
    RecoveryOffer offer;
};
// Every session with something to recover (find_recovery's `available`): each of `projects` (the
// recent files, say; other paths are skipped) and each autosave in `autosave_dir` (where unsaved
// photos autosave, as DIR/.NAME.pelt.autosave.pelt), newest autosave first, each once. A folder
// or file that cannot be read is skipped.
std::vector<RecoverableSession> find_recoverable_sessions(const std::vector<std::string>& projects,
                                                          const std::string& autosave_dir);

}  // namespace pelt
