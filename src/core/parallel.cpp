#include "pelt/parallel.hpp"

#include <tbb/blocked_range.h>
#include <tbb/global_control.h>
#include <tbb/parallel_for.h>
#include <tbb/task_arena.h>

#include <algorithm>

#include "pelt/error.hpp"

namespace pelt {

struct ThreadLimit::Impl {
    std::unique_ptr<tbb::global_control> control;
};

ThreadLimit::ThreadLimit(int n) : impl_(std::make_unique<Impl>()) {
    if (n > 0)
        impl_->control = std::make_unique<tbb::global_control>(
            tbb::global_control::max_allowed_parallelism, std::size_t(n));
}

ThreadLimit::~ThreadLimit() = default;

int thread_count() {
    return int(std::min<std::size_t>(
        tbb::global_control::active_value(tbb::global_control::max_allowed_parallelism),
        std::size_t(tbb::this_task_arena::max_concurrency())));
}

void with_threads(int n, const std::function<void()>& f) {
    if (n <= 0) {
        f();
        return;
    }
    tbb::task_arena arena(n);
    arena.execute(f);
}

void for_each_chunk(std::size_t chunks, const std::function<void(std::size_t)>& body) {
    if (chunks == 0) return;
    if (chunks == 1) {
        body(0);
        return;
    }
    tbb::parallel_for(
        tbb::blocked_range<std::size_t>(0, chunks, 1),
        [&](const tbb::blocked_range<std::size_t>& r) {
            for (std::size_t c = r.begin(); c != r.end(); ++c) body(c);
        },
        tbb::simple_partitioner());
}

void parallel_ranges(std::size_t n, std::size_t grain,
                     const std::function<void(std::size_t, std::size_t, std::size_t)>& body) {
    if (n == 0) return;
    grain = std::max<std::size_t>(grain, 1);
    const std::size_t chunks = (n + grain - 1) / grain;
    for_each_chunk(chunks, [&](std::size_t c) {
        const std::size_t b = c * grain;
        body(b, std::min(n, b + grain), c);
    });
}

void check_cancelled(const TaskControl* control) {
    if (control && control->cancelled()) throw CancelledError();
}

}  // namespace pelt
