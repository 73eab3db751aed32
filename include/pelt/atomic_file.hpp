// A file that appears whole or not at all: written beside the target under a temporary name,
// flushed to disk, then renamed over it.
//
// The temporary, ".NAME.pelt-tmp-PID-N" in the target's folder, is created exclusively and never
// through a link (O_CREAT | O_EXCL | O_NOFOLLOW), so a name planted in a shared folder cannot
// redirect the write. Temporaries left by a process that was killed (its PID no longer runs) are
// removed when the next file is written into that folder.
//
// What may be replaced (the output policy, docs/file-format.md "Outputs of pelt-cli"): a target
// that exists must be a regular file. A device, FIFO, socket, folder or symbolic link at the
// target's name is refused before anything is written and checked again just before the rename, so
// `-o /dev/null` or a planted link never turns into a regular file where the system expects a
// special one.
//
// A command with several outputs writes each into its own AtomicFile and then calls
// publish_together(): every file is complete and on disk before the first is renamed, and the
// renames run under an exclusive lock on each output folder, so two Pelt processes publishing to
// the same names never interleave (the last one's set wins whole). A kill between two renames can
// still leave a new EXR beside an old PNG: the files of one set carry the same tag
// (set_tag(): "pelt:output_set" in EXR and PNG metadata), by which a reader tells.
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
    // The tag of the set of outputs this file belongs to (written into its metadata by the image
    // writers); empty: none.
    const std::string& set_tag() const { return tag_; }
    void set_set_tag(std::string tag) { tag_ = std::move(tag); }
    const std::string& temporary() const { return temp_; }

    void finish();   // flush, fsync and close the temporary (the target is untouched)
    void publish();  // rename the finished temporary over the target (checked again first)
    void commit();   // both, the rename under its folder's lock (publish_together of this one)

private:
    std::string target_, temp_, tag_;
    std::FILE* f_ = nullptr;
    bool finished_ = false, published_ = false;
};

// Why `path` may not be replaced by an output, or "" when it may: it exists and is not a regular
// file (names what it is: "is a character device", "is a symbolic link to '...'").
std::string output_target_problem(const std::string& path);

// An exclusive flock() of the folders holding `files` while it lives, each folder once, taken in
// the order of their device and inode so two holders never wait on each other in a circle: what
// Pelt processes take before they rename outputs or take, replace or remove a project's lock
// file. A folder that cannot be opened or locked (no read permission, a file system without flock
// on folders) is passed unlocked. Never taken twice on one folder by one thread (flock would wait
// for itself).
class FolderLocks {
public:
    explicit FolderLocks(const std::vector<std::string>& files);
    ~FolderLocks();
    FolderLocks(const FolderLocks&) = delete;
    FolderLocks& operator=(const FolderLocks&) = delete;

private:
    std::vector<int> fds_;
};

// Finishes every file, then renames them into place in order, holding FolderLocks on the output
// folders for the renames.
void publish_together(const std::vector<AtomicFile*>& files);

// A tag for a set of outputs: 16 hex digits of a 64-bit digest of `what` (the bytes that decide
// the outputs: the same work gives the same tag, so the same bytes).
std::string output_set_tag(const void* what, std::size_t bytes);

// The outputs of one command: each is added and written into, then all are published together.
// Every file added carries the set's tag (set_tag) when one was given before it was added.
class OutputFiles {
public:
    void set_tag(std::string tag) { tag_ = std::move(tag); }
    AtomicFile& add(const std::string& target) {
        files_.push_back(std::make_unique<AtomicFile>(target));
        files_.back()->set_set_tag(tag_);
        return *files_.back();
    }
    void publish() {
        std::vector<AtomicFile*> all;
        for (auto& f : files_) all.push_back(f.get());
        publish_together(all);
    }

private:
    std::vector<std::unique_ptr<AtomicFile>> files_;
    std::string tag_;
};

// Removes the temporaries of AtomicFile and of project saves in `folder` whose process is gone
// (a name with the PID of a process that no longer runs, owned by this user).
void remove_stale_temporaries(const std::string& folder);

// Throws ProcessingError naming `target` if its folder has less than `bytes` free, with both
// numbers in the message (checked before a large file is written, not after).
void check_free_space(const std::string& target, std::uint64_t bytes);

}  // namespace pelt
