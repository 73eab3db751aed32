#include <catch2/catch.hpp>
#include <atomic>
#include <vector>

#include "pelt/error.hpp"
#include "pelt/parallel.hpp"

using namespace pelt;

TEST_CASE("parallel_ranges covers every item once in fixed chunks", "[parallel]") {
    std::vector<std::atomic<int>> hits(1000);
    std::vector<std::size_t> chunk_of(1000);
    parallel_ranges(1000, 64, [&](std::size_t b, std::size_t e, std::size_t c) {
        for (std::size_t i = b; i < e; ++i) {
            hits[i]++;
            chunk_of[i] = c;
        }
    });
    for (std::size_t i = 0; i < 1000; ++i) {
        CHECK(hits[i] == 1);
        CHECK(chunk_of[i] == i / 64);
    }
}

TEST_CASE("ThreadLimit limits the worker count and restores it", "[parallel]") {
    const int before = thread_count();
    {
        ThreadLimit one(1);
        CHECK(thread_count() == 1);
    }
    CHECK(thread_count() == before);
    TaskControl c;
    CHECK_NOTHROW(check_cancelled(&c));
    c.cancel();
    CHECK_THROWS_AS(check_cancelled(&c), CancelledError);
}
