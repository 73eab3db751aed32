// Deterministic parallel loops. Work is cut into chunks whose boundaries depend only on
// the problem size, never on the thread count, so reductions combined in chunk order give
// bit-identical results with 1 or N threads.
#pragma once

#include <atomic>
#include <cstddef>
#include <functional>
#include <string_view>
#include <memory>

namespace pelt {

// Limits the threads pelt_core uses while this object lives. n <= 0 means all cores.
class ThreadLimit {
public:
    explicit ThreadLimit(int n);
    ~ThreadLimit();
    ThreadLimit(const ThreadLimit&) = delete;
    ThreadLimit& operator=(const ThreadLimit&) = delete;

private:
    struct Impl;
    std::unique_ptr<Impl> impl_;
};

// Number of worker threads pelt_core will use now.
int thread_count();

// Runs f with pelt_core's parallel work (and Embree's) on at most n threads, the calling one
// included (n <= 0: no limit), without limiting other threads' work meanwhile: a background task
// (the app's save) leaves the other cores to the window. The results are those of any thread
// count (pelt_core's work is deterministic whatever it is). Exceptions from f propagate.
void with_threads(int n, const std::function<void()>& f);

// Calls body(chunk) for chunk in [0, chunks), in parallel, each exactly once.
void for_each_chunk(std::size_t chunks, const std::function<void(std::size_t)>& body);

// Splits [0, n) into ceil(n / grain) chunks of `grain` items (the last may be shorter) and
// calls body(begin, end, chunk) for each in parallel.
void parallel_ranges(std::size_t n, std::size_t grain,
                     const std::function<void(std::size_t, std::size_t, std::size_t)>& body);

// Cooperative cancellation and progress for long work (depth, groom, render).
class TaskControl {
public:
    TaskControl() = default;
    // A part of `parent`'s work: cancelled when the parent is, and its progress in [0, 1]
    // reported to the parent as [from, to] of the parent's (a stage of a longer task).
    TaskControl(const TaskControl& parent, float from, float to) : parent_(&parent), from_(from), to_(to) {}
    TaskControl(const TaskControl&) = delete;
    TaskControl& operator=(const TaskControl&) = delete;
    void cancel() noexcept { cancelled_.store(true, std::memory_order_relaxed); }
    bool cancelled() const noexcept { return cancelled_.load(std::memory_order_relaxed) || (parent_ && parent_->cancelled()); }
    // Called with a fraction in [0, 1]; may be called from worker threads.
    std::function<void(float)> on_progress;
    void report(float fraction) const {
        if (on_progress) on_progress(fraction);
        if (parent_) parent_->report(from_ + (to_ - from_) * fraction);
    }
    // Which stage of a longer task runs now, passed up to the parents: a name the caller knows
    // ("calibrate", "render"), and step of steps where it counts them (0 of 0: it does not). A
    // progress bar says what the wait is for and times each stage by its own pace.
    std::function<void(std::string_view stage, int step, int steps)> on_stage;
    void stage(std::string_view name, int step = 0, int steps = 0) const {
        if (on_stage) on_stage(name, step, steps);
        if (parent_) parent_->stage(name, step, steps);
    }

private:
    std::atomic<bool> cancelled_{false};
    const TaskControl* parent_ = nullptr;
    float from_ = 0.0f, to_ = 1.0f;
};

// Throws CancelledError if control is non-null and cancelled.
void check_cancelled(const TaskControl* control);

}  // namespace pelt
