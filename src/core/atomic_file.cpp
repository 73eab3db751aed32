#include "pelt/atomic_file.hpp"

#include <fcntl.h>
#include <signal.h>
#include <sys/file.h>
#include <sys/stat.h>
#include <sys/statvfs.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <cstring>
#include <filesystem>
#include <random>

#include "pelt/error.hpp"

namespace fs = std::filesystem;

namespace pelt {

namespace {

[[noreturn]] void fail(const std::string& target, const std::string& why) {
    throw ProcessingError(target + ": cannot write: " + why);
}

bool all_digits(const std::string& s) {
    if (s.empty() || s.size() > 9) return false;
    for (char c : s)
        if (c < '0' || c > '9') return false;
    return true;
}

// The PID in a temporary's name: ".NAME.pelt-tmp-PID-N" or ".NAME.save-PID-N"; 0 if none.
pid_t temporary_pid(const std::string& name) {
    if (name.size() < 2 || name[0] != '.') return 0;
    for (const char* mark : {".pelt-tmp-", ".save-"}) {
        const std::size_t at = name.rfind(mark);
        if (at == std::string::npos || at == 0) continue;
        const std::string rest = name.substr(at + std::strlen(mark));
        const std::size_t dash = rest.find('-');
        if (dash == std::string::npos || !all_digits(rest.substr(0, dash)) || !all_digits(rest.substr(dash + 1))) continue;
        return pid_t(std::stol(rest.substr(0, dash)));
    }
    return 0;
}

std::string folder_of(const std::string& target) {
    const fs::path dir = fs::path(target).parent_path();
    return dir.empty() ? std::string(".") : dir.string();
}

}  // namespace

FolderLocks::FolderLocks(const std::vector<std::string>& files) {
    std::vector<std::pair<std::pair<dev_t, ino_t>, int>> held;
    for (const std::string& f : files) {
        const int fd = ::open(folder_of(f).c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
        if (fd < 0) continue;  // what is wrong with the folder is reported by the work itself
        struct stat st {};
        if (::fstat(fd, &st) != 0) {
            ::close(fd);
            continue;
        }
        const std::pair<dev_t, ino_t> id{st.st_dev, st.st_ino};
        bool seen = false;
        for (const auto& h : held) seen = seen || h.first == id;
        if (seen) ::close(fd);
        else held.emplace_back(id, fd);
    }
    std::sort(held.begin(), held.end());
    for (const auto& h : held) {
        fds_.push_back(h.second);
        while (::flock(h.second, LOCK_EX) != 0 && errno == EINTR) {
        }
    }
}

FolderLocks::~FolderLocks() {
    for (const int fd : fds_) ::close(fd);  // closing drops the lock
}

std::string output_target_problem(const std::string& path) {
    struct stat st {};
    if (::lstat(path.c_str(), &st) != 0) return "";  // not there (or unreadable: the write reports)
    if (S_ISREG(st.st_mode)) return "";
    const char* rule = ": an output replaces the file at its name, so that name must hold a regular file or nothing yet";
    if (S_ISLNK(st.st_mode)) {
        std::error_code ec;
        const fs::path to = fs::read_symlink(path, ec);
        return "is a symbolic link" + (ec ? std::string() : " (to '" + to.string() + "')") +
               "; outputs are never written through or over a link: name the file itself";
    }
    const char* what = S_ISDIR(st.st_mode)    ? "is a folder"
                       : S_ISCHR(st.st_mode)  ? "is a character device"
                       : S_ISBLK(st.st_mode)  ? "is a block device"
                       : S_ISFIFO(st.st_mode) ? "is a FIFO (named pipe)"
                       : S_ISSOCK(st.st_mode) ? "is a socket"
                                              : "is not a regular file";
    return std::string(what) + rule;
}

std::string output_set_tag(const void* what, std::size_t bytes) {
    // 64-bit words folded with a multiply-xorshift (wyhash-like), then the tail; not cryptographic,
    // only a fingerprint that tells the outputs of different work apart.
    const auto* p = static_cast<const unsigned char*>(what);
    std::uint64_t h = 0x9e3779b97f4a7c15ull ^ std::uint64_t(bytes);
    auto mix = [](std::uint64_t x) {
        x ^= x >> 30;
        x *= 0xbf58476d1ce4e5b9ull;
        x ^= x >> 27;
        x *= 0x94d049bb133111ebull;
        return x ^ (x >> 31);
    };
    std::size_t i = 0;
    for (; i + 8 <= bytes; i += 8) {
        std::uint64_t w;
        std::memcpy(&w, p + i, 8);
        h = (h ^ w) * 0x100000001b3ull;
        h ^= h >> 29;
    }
    std::uint64_t tail = 0;
    for (std::size_t k = 0; i + k < bytes; ++k) tail |= std::uint64_t(p[i + k]) << (8 * k);
    h = mix(h ^ mix(tail));
    char buf[17];
    std::snprintf(buf, sizeof buf, "%016llx", static_cast<unsigned long long>(h));
    return buf;
}

void remove_stale_temporaries(const std::string& folder) {
    std::error_code ec;
    for (fs::directory_iterator it(folder, ec), end; !ec && it != end; it.increment(ec)) {
        const std::string n = it->path().filename().string();
        const pid_t pid = temporary_pid(n);
        if (pid <= 0 || pid == ::getpid()) continue;
        if (::kill(pid, 0) == 0 || errno == EPERM) continue;  // still running (or another user's)
        struct stat st {};
        if (::lstat(it->path().c_str(), &st) != 0 || !S_ISREG(st.st_mode) || st.st_uid != ::geteuid()) continue;
        std::error_code rm;
        fs::remove(it->path(), rm);
    }
}

void check_free_space(const std::string& target, std::uint64_t bytes) {
    struct statvfs vfs {};
    if (::statvfs(folder_of(target).c_str(), &vfs) != 0) return;  // unknown: the write itself reports
    const std::uint64_t free_bytes = std::uint64_t(vfs.f_bavail) * std::uint64_t(vfs.f_frsize);
    if (bytes > free_bytes) {
        char buf[200];
        std::snprintf(buf, sizeof buf, "needs %.3g GB but its folder has only %.3g GB free", double(bytes) / 1e9,
                      double(free_bytes) / 1e9);
        fail(target, buf);
    }
}

AtomicFile::AtomicFile(const std::string& target) : target_(target) {
    static std::atomic<unsigned> counter{0};
    const fs::path p(target);
    std::error_code ec;
    if (p.filename().empty()) fail(target, "names a folder, not a file");
    if (!p.parent_path().empty() && !fs::is_directory(p.parent_path(), ec))
        fail(target, "folder '" + p.parent_path().string() + "' does not exist");
    if (const std::string why = output_target_problem(target); !why.empty()) fail(target, why);
    remove_stale_temporaries(folder_of(target));
    // The first try takes the next number of this process; names taken (by a link someone planted,
    // say) make the later tries random, so no number of planted names can block a write.
    std::random_device entropy;
    for (int attempt = 0;; ++attempt) {
        const unsigned n = attempt < 4 ? counter.fetch_add(1) : unsigned(entropy() % 1000000000u);
        temp_ = (p.parent_path() / ("." + p.filename().string() + ".pelt-tmp-" + std::to_string(::getpid()) + "-" +
                                    std::to_string(n % 1000000000u)))
                    .string();
        const int fd = ::open(temp_.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_NOFOLLOW | O_CLOEXEC, 0644);
        if (fd >= 0) {
            f_ = ::fdopen(fd, "wb");
            if (!f_) {
                const int e = errno;
                ::close(fd);
                ::unlink(temp_.c_str());
                fail(target, std::strerror(e));
            }
            return;
        }
        if (errno != EEXIST || attempt >= 100) {
            const int e = errno;
            temp_.clear();
            fail(target, std::string("cannot create a temporary file in its folder: ") + std::strerror(e));
        }
    }
}

AtomicFile::~AtomicFile() {
    if (f_) std::fclose(f_);
    if (!published_ && !temp_.empty()) ::unlink(temp_.c_str());
}

void AtomicFile::write(const void* data, std::size_t bytes) {
    if (!f_) fail(target_, "the file is already closed");
    if (bytes && std::fwrite(data, 1, bytes, f_) != bytes) fail(target_, std::strerror(errno));
}

void AtomicFile::finish() {
    if (finished_) return;
    if (!f_) fail(target_, "the file is not open");
    if (std::fflush(f_) != 0) fail(target_, std::strerror(errno));
    if (::fsync(::fileno(f_)) != 0) fail(target_, std::strerror(errno));
    const int rc = std::fclose(f_);
    f_ = nullptr;
    if (rc != 0) fail(target_, std::strerror(errno));
    finished_ = true;
}

void AtomicFile::publish() {
    if (published_) return;
    if (!finished_) fail(target_, "published before it was finished");
    // Again at the last moment: a special file put at the name while the work ran is not replaced.
    if (const std::string why = output_target_problem(target_); !why.empty()) fail(target_, why);
    if (::rename(temp_.c_str(), target_.c_str()) != 0) fail(target_, std::strerror(errno));
    published_ = true;
}

void AtomicFile::commit() { publish_together({this}); }

void publish_together(const std::vector<AtomicFile*>& files) {
    for (AtomicFile* f : files) f->finish();
    std::vector<std::string> targets;
    for (const AtomicFile* f : files) targets.push_back(f->target());
    const FolderLocks lock(targets);
    for (AtomicFile* f : files) f->publish();
}

}  // namespace pelt
