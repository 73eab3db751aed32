#include "atomic_file.hpp"

#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <cstring>
#include <filesystem>

#include "pelt/error.hpp"

namespace fs = std::filesystem;

namespace pelt {

namespace {
[[noreturn]] void fail(const std::string& target, const std::string& why) {
    throw ProcessingError(target + ": cannot write: " + why);
}
}  // namespace

AtomicFile::AtomicFile(const std::string& target) : target_(target) {
    static std::atomic<unsigned> counter{0};
    const fs::path p(target);
    std::error_code ec;
    if (!p.parent_path().empty() && !fs::is_directory(p.parent_path(), ec))
        fail(target, "folder '" + p.parent_path().string() + "' does not exist");
    if (fs::is_directory(p, ec)) fail(target, "is a folder");
    temp_ = (p.parent_path() / ("." + p.filename().string() + ".pelt-tmp-" + std::to_string(::getpid()) + "-" +
                                std::to_string(counter.fetch_add(1))))
                .string();
    f_ = std::fopen(temp_.c_str(), "wb");
    if (!f_) fail(target, std::strerror(errno));
}

AtomicFile::~AtomicFile() {
    if (f_) std::fclose(f_);
    if (!committed_) {
        std::error_code ec;
        fs::remove(temp_, ec);
    }
}

void AtomicFile::write(const void* data, std::size_t bytes) {
    if (bytes && std::fwrite(data, 1, bytes, f_) != bytes) fail(target_, std::strerror(errno));
}

void AtomicFile::commit() {
    if (std::fflush(f_) != 0) fail(target_, std::strerror(errno));
    if (::fsync(::fileno(f_)) != 0) fail(target_, std::strerror(errno));
    if (std::fclose(f_) != 0) {
        f_ = nullptr;
        fail(target_, std::strerror(errno));
    }
    f_ = nullptr;
    std::error_code ec;
    fs::rename(temp_, target_, ec);
    if (ec) fail(target_, ec.message());
    committed_ = true;
}

}  // namespace pelt
