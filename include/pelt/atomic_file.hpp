// A file that appears whole or not at all: written beside the target under a temporary name,
// flushed to disk, then renamed over it.
//
// The temporary, ".NAME.pelt-tmp-PID-N" in the target's folder, is created exclusively and never
// through a link (O_CREAT | O_EXCL | O_NOFOLLOW), so a name planted in a shared folder cannot
// redirect the write. Temporaries left by a process that was killed (its PID no longer runs) are
// removed when the next file is written into that folder.
//
// A command with several outputs writes each into its own AtomicFile and then calls
// publish_together(): every file is complete and on disk before the first is renamed, so a kill
// never leaves a new EXR beside an old PNG from a half-finished command.
#pragma once

#include <cstdint>
#include <cstdio>
#include <memory>
#include <string>
#include <vector>

namespace pelt {

class AtomicFile {
public:
    explicit AtomicFile(const std::string& target);  // throws ProcessingError naming the target
    ~AtomicFile();                                    // removes the temporary if not published
    AtomicFile(const AtomicFile&) = delete;
    AtomicFile& operator=(const AtomicFile&) = delete;

    void write(const void* data, std::size_t bytes);
    void write(const std::string& text) { write(text.data(), text.size()); }
    std::FILE* stream() { return f_; }
    const std::string& target() const { return target_; }
    const std::string& temporary() const { return temp_; }

    void finish();   // flush, fsync and close the temporary (the target is untouched)
    void publish();  // rename the finished temporary over the target
    void commit() {  // both
        finish();
        publish();
    }

private:
    std::string target_, temp_;
    std::FILE* f_ = nullptr;
    bool finished_ = false, published_ = false;
};

// Finishes every file, then renames them into place in order.
void publish_together(const std::vector<AtomicFile*>& files);

// The outputs of one command: each is added and written into, then all are published together.
class OutputFiles {
public:
    AtomicFile& add(const std::string& target) {
        files_.push_back(std::make_unique<AtomicFile>(target));
        return *files_.back();
    }
    void publish() {
        std::vector<AtomicFile*> all;
        for (auto& f : files_) all.push_back(f.get());
        publish_together(all);
    }

private:
    std::vector<std::unique_ptr<AtomicFile>> files_;
};

// Removes the temporaries of AtomicFile and of project saves in `folder` whose process is gone
// (a name with the PID of a process that no longer runs, owned by this user).
void remove_stale_temporaries(const std::string& folder);

// Throws ProcessingError naming `target` if its folder has less than `bytes` free, with both
// numbers in the message (checked before a large file is written, not after).
void check_free_space(const std::string& target, std::uint64_t bytes);

}  // namespace pelt
