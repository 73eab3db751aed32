// A file that appears whole or not at all: written beside the target under a temporary name,
// flushed to disk, then renamed over it. Internal to pelt_core.
#pragma once

#include <cstdio>
#include <string>

namespace pelt {

class AtomicFile {
public:
    explicit AtomicFile(const std::string& target);  // throws ProcessingError naming the target
    ~AtomicFile();                                    // removes the temporary if not committed
    AtomicFile(const AtomicFile&) = delete;
    AtomicFile& operator=(const AtomicFile&) = delete;

    void write(const void* data, std::size_t bytes);
    void write(const std::string& text) { write(text.data(), text.size()); }
    std::FILE* stream() { return f_; }
    void commit();  // flush, fsync, rename into place

private:
    std::string target_, temp_;
    std::FILE* f_ = nullptr;
    bool committed_ = false;
};

}  // namespace pelt
