#include "pelt/autosave.hpp"

#include <fcntl.h>
#include <pwd.h>
#include <sys/stat.h>
#include <set>
#include <algorithm>
#include <sys/file.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <ctime>
#include <nlohmann/json.hpp>

#include "pelt/atomic_file.hpp"
#include "pelt/error.hpp"
#include "pelt/project.hpp"

namespace fs = std::filesystem;

namespace pelt {

namespace {

std::string sidecar(const std::string& project_path, const char* suffix) {
    const fs::path p(project_path);
    return (p.parent_path() / ("." + p.filename().string() + suffix)).string();
}

std::string read_fd(int fd) {
    std::string s;
    char buf[512];
    ::lseek(fd, 0, SEEK_SET);
    for (;;) {
        const ssize_t k = ::read(fd, buf, sizeof buf);
        if (k <= 0 || s.size() > 4096) break;
        s.append(buf, std::size_t(k));
    }
    return s;
}

LockOwner parse_owner(const std::string& text) {
    LockOwner o;
    try {
        const nlohmann::json j = nlohmann::json::parse(text);
        o.pid = j.value("pid", 0L);
        o.host = j.value("host", "");
        o.started = j.value("started", "");
    } catch (const std::exception&) {
        o.host = "(unreadable lock file)";
    }
    return o;
}

std::string now_iso() {
    const std::time_t t = std::time(nullptr);
    std::tm tm{};
    gmtime_r(&t, &tm);
    char b[32];
    std::strftime(b, sizeof b, "%Y-%m-%dT%H:%M:%SZ", &tm);
    return b;
}

std::string host_name() {
    char h[256] = {};
    ::gethostname(h, sizeof h - 1);
    return h;
}

}  // namespace

std::string autosave_path_for(const std::string& project_path) { return sidecar(project_path, ".autosave.pelt"); }
std::string lock_path_for(const std::string& project_path) { return sidecar(project_path, ".lock"); }

std::string LockOwner::describe() const {
    std::string s = user.empty() ? std::string("another session") : user;
    if (pid > 0 || !host.empty()) {
        s += " (";
        if (pid > 0) s += "process " + std::to_string(pid);
        if (!host.empty()) s += std::string(pid > 0 ? " " : "") + "on " + host;
        s += ")";
    }
    return s;
}

namespace {

std::string user_name(uid_t uid) {
    struct passwd pw {};
    struct passwd* found = nullptr;
    std::vector<char> buf(4096);
    if (::getpwuid_r(uid, &pw, buf.data(), buf.size(), &found) == 0 && found && found->pw_name) return found->pw_name;
    return "user " + std::to_string(uid);
}

[[noreturn]] void lock_failed(const std::string& path, const std::string& why) {
    throw ProcessingError(path + ": cannot take the project's lock: " + why);
}

// The lock file at `path` as a regular file of one name, or a ProcessingError saying what it is.
void check_plain(const std::string& path, const struct stat& st) {
    if (S_ISLNK(st.st_mode)) lock_failed(path, "it is a symbolic link, which Pelt never follows (remove it)");
    if (!S_ISREG(st.st_mode)) lock_failed(path, "it is not a regular file (remove it)");
    if (st.st_nlink != 1) lock_failed(path, "it has " + std::to_string(st.st_nlink) + " names (a hard link to another file?), so writing it would change that file too (remove it)");
}

}  // namespace

SessionLock::SessionLock(const std::string& project_path) : path_(lock_path_for(project_path)) {
    const FolderLocks folder({path_});
    struct stat st {};
    int fd = -1;
    if (::lstat(path_.c_str(), &st) == 0) {
        check_plain(path_, st);
        fd = ::open(path_.c_str(), O_RDWR | O_NOFOLLOW | O_CLOEXEC);
        if (fd < 0 && (errno == EACCES || errno == EPERM)) {
            // Another user's lock: theirs while it is held; when it is not, their session crashed,
            // and the file is replaced by ours if this user may (a folder both may write).
            const int ro = ::open(path_.c_str(), O_RDONLY | O_NOFOLLOW | O_CLOEXEC);
            if (ro < 0) lock_failed(path_, std::strerror(errno));
            previous_ = parse_owner(read_fd(ro));
            previous_.user = user_name(st.st_uid);
            const bool running = ::flock(ro, LOCK_SH | LOCK_NB) != 0;
            ::close(ro);
            if (running) {
                state_ = LockState::HeldElsewhere;
                return;
            }
            if (::unlink(path_.c_str()) != 0) {
                state_ = LockState::NotOurs;
                return;
            }
            state_ = LockState::AcquiredAfterCrash;
        } else if (fd < 0) {
            lock_failed(path_, std::strerror(errno));
        }
    }
    if (fd < 0) {
        fd = ::open(path_.c_str(), O_RDWR | O_CREAT | O_EXCL | O_NOFOLLOW | O_CLOEXEC, 0644);
        if (fd < 0) lock_failed(path_, std::strerror(errno));
    }
    if (::fstat(fd, &st) != 0) {
        const std::string why = std::strerror(errno);
        ::close(fd);
        lock_failed(path_, why);
    }
    try {
        check_plain(path_, st);  // what was opened, not what the name held a moment before
    } catch (...) {
        ::close(fd);
        throw;
    }
    if (::flock(fd, LOCK_EX | LOCK_NB) != 0) {
        state_ = LockState::HeldElsewhere;
        previous_ = parse_owner(read_fd(fd));
        previous_.user = user_name(st.st_uid);
        ::close(fd);
        return;
    }
    const std::string old = read_fd(fd);
    if (!old.empty()) {
        state_ = LockState::AcquiredAfterCrash;
        previous_ = parse_owner(old);
        previous_.user = user_name(st.st_uid);
    }
    const std::string me = nlohmann::json{{"pid", long(::getpid())}, {"host", host_name()}, {"started", now_iso()}}.dump() + "\n";
    if (::ftruncate(fd, 0) != 0 || ::pwrite(fd, me.data(), me.size(), 0) != ssize_t(me.size())) {
        const std::string why = std::strerror(errno);
        ::close(fd);
        throw ProcessingError(path_ + ": cannot write the lock file: " + why);
    }
    ::fsync(fd);
    fd_ = fd;
    dev_ = st.st_dev;
    ino_ = st.st_ino;
}

SessionLock::~SessionLock() { release(); }

void SessionLock::release() {
    if (fd_ < 0) return;
    {
        // Removed only while the name is still the file this session locked, and before the lock
        // goes, so nobody takes a file about to vanish.
        const FolderLocks folder({path_});
        struct stat st {};
        if (::lstat(path_.c_str(), &st) == 0 && st.st_dev == dev_ && st.st_ino == ino_) ::unlink(path_.c_str());
        ::close(fd_);
    }
    fd_ = -1;
}

Autosaver::Autosaver(const std::string& project_path, std::chrono::milliseconds interval,
                     std::function<void(const AutosaveEvent&)> on_event)
    : autosave_(autosave_path_for(project_path)), interval_(interval), on_event_(std::move(on_event)) {
    if (interval_.count() <= 0) throw UsageError("autosave interval must be positive");
    worker_ = std::thread([this] { run(); });
}

Autosaver::~Autosaver() {
    {
        std::lock_guard<std::mutex> l(m_);
        stop_ = true;
    }
    cv_.notify_all();
    worker_.join();
}

void Autosaver::update(Document snapshot, std::vector<Image> layer_pictures) {
    std::lock_guard<std::mutex> l(m_);
    pending_ = std::move(snapshot);
    pending_pictures_ = std::move(layer_pictures);
    ++generation_;
}

bool Autosaver::write_pending(std::unique_lock<std::mutex>& lock) {
    if (writing_ || !pending_ || written_generation_ == generation_) return false;
    Document doc = *pending_;  // the snapshot stays pending until written, in case of failure
    std::vector<Image> pictures = pending_pictures_;
    const std::uint64_t gen = generation_;
    writing_ = true;
    lock.unlock();
    AutosaveEvent ev;
    ev.generation = gen;
    try {
        ProjectSaveOptions o;
        if (!pictures.empty()) o.layer_pictures = &pictures;
        save_project(doc, autosave_, o);
        ev.ok = true;
    } catch (const std::exception& e) {
        ev.error = e.what();
    }
    lock.lock();
    writing_ = false;
    if (ev.ok) {
        written_generation_ = std::max(written_generation_, gen);
        ++saves_;
        last_error_.clear();
    } else {
        last_error_ = ev.error;
    }
    done_cv_.notify_all();
    if (on_event_) {
        lock.unlock();
        on_event_(ev);
        lock.lock();
    }
    return ev.ok;
}

void Autosaver::run() {
    std::unique_lock<std::mutex> lock(m_);
    while (!stop_) {
        cv_.wait_for(lock, interval_, [this] { return stop_; });
        if (stop_) break;
        write_pending(lock);
    }
}

bool Autosaver::save_now() {
    std::unique_lock<std::mutex> lock(m_);
    done_cv_.wait(lock, [this] { return !writing_; });
    if (!pending_) return false;
    if (written_generation_ == generation_) return true;
    return write_pending(lock);  // asked for explicitly (before quitting): on the caller's thread
}

void Autosaver::discard() {
    std::unique_lock<std::mutex> lock(m_);
    done_cv_.wait(lock, [this] { return !writing_; });
    pending_.reset();
    pending_pictures_.clear();
    written_generation_ = generation_;
    std::error_code ec;
    fs::remove(autosave_, ec);
    fs::remove(backup_path_for(autosave_), ec);
}

std::uint64_t Autosaver::saves() const {
    std::lock_guard<std::mutex> l(m_);
    return saves_;
}

std::string Autosaver::last_error() const {
    std::lock_guard<std::mutex> l(m_);
    return last_error_;
}

RecoveryOffer find_recovery(const std::string& project_path) {
    RecoveryOffer r;
    r.autosave_path = autosave_path_for(project_path);
    std::error_code ec;
    if (!fs::exists(r.autosave_path, ec)) return r;
    r.autosave_time = fs::last_write_time(r.autosave_path, ec);
    r.project_exists = fs::exists(project_path, ec);
    if (r.project_exists) r.project_time = fs::last_write_time(project_path, ec);
    const std::string lock = lock_path_for(project_path);
    struct stat st {};
    if (::lstat(lock.c_str(), &st) == 0 && S_ISREG(st.st_mode)) {
        // Read, never followed (a link) or waited on (a FIFO put there is not S_ISREG).
        const int fd = ::open(lock.c_str(), O_RDONLY | O_NOFOLLOW | O_NONBLOCK | O_CLOEXEC);
        if (fd >= 0) {
            r.owner = parse_owner(read_fd(fd));
            r.owner.user = user_name(st.st_uid);
            if (::flock(fd, LOCK_SH | LOCK_NB) != 0) r.held_elsewhere = true;
            else r.crashed = true;
            ::close(fd);
        }
    }
    if (r.held_elsewhere) return r;
    r.available = !r.project_exists || r.autosave_time >= r.project_time;
    return r;
}

Document recover_autosave(const RecoveryOffer& offer) { return load_project(offer.autosave_path); }

bool discard_autosave(const std::string& project_path) {
    // The lock first: while it is held here nobody can start autosaving this project, and a
    // session that holds it keeps its autosave. Its release removes the stale lock file too.
    SessionLock lock(project_path);
    if (!lock.held()) return false;
    std::error_code ec;
    fs::remove(autosave_path_for(project_path), ec);
    fs::remove(backup_path_for(autosave_path_for(project_path)), ec);
    return true;
}

std::vector<RecoverableSession> find_recoverable_sessions(const std::vector<std::string>& projects,
                                                          const std::string& autosave_dir) {
    std::vector<RecoverableSession> out;
    std::set<std::string> seen;
    auto consider = [&](const std::string& project) {
        std::error_code ec;
        const fs::path abs = fs::weakly_canonical(fs::absolute(project, ec), ec);
        const std::string key = ec ? project : abs.string();
        if (!seen.insert(key).second) return;
        RecoveryOffer offer = find_recovery(key);
        if (offer.available) out.push_back({key, std::move(offer)});
    };
    for (const std::string& p : projects)
        if (is_project_path(p)) consider(p);
    // DIR/.NAME.pelt.autosave.pelt stands for DIR/NAME.pelt.
    const std::string prefix = ".", suffix = ".pelt.autosave.pelt";
    std::error_code ec;
    if (!autosave_dir.empty() && fs::is_directory(autosave_dir, ec))
        for (fs::directory_iterator it(autosave_dir, ec), end; !ec && it != end; it.increment(ec)) {
            const std::string name = it->path().filename().string();
            if (name.size() <= prefix.size() + suffix.size() || name.compare(0, prefix.size(), prefix) != 0 ||
                name.compare(name.size() - suffix.size(), suffix.size(), suffix) != 0)
                continue;
            const std::string base = name.substr(prefix.size(), name.size() - prefix.size() - suffix.size());
            consider((fs::path(autosave_dir) / (base + ".pelt")).string());
        }
    std::stable_sort(out.begin(), out.end(), [](const RecoverableSession& a, const RecoverableSession& b) {
        return a.offer.autosave_time > b.offer.autosave_time;
    });
    return out;
}

}  // namespace pelt
