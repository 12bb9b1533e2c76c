// A fixed pool of worker threads running parallel-for loops; the calling thread takes part.
#pragma once

#include <condition_variable>
#include <cstddef>
#include <exception>
#include <functional>
#include <mutex>
#include <thread>
#include <vector>

namespace surlens {

class ThreadPool {
  public:
    explicit ThreadPool(int threads);  // total threads including the caller; 0: hardware count
    ~ThreadPool();
    ThreadPool(const ThreadPool&) = delete;
    ThreadPool& operator=(const ThreadPool&) = delete;

    int size() const { return static_cast<int>(workers_.size()) + 1; }
    // Calls fn(i) for i in [0, n) across the pool; returns when all are done. Loops of several
    // callers run at once: the workers take their items in turn, one item of each loop in
    // flight, so that a short loop (a small frame's tiles) finishes in about its own time while a
    // long one (a huge frame) runs, instead of waiting for it. Each caller works on its own
    // loop's items. Exceptions from fn are rethrown (the first one); the loop's remaining items
    // are then skipped.
    void ParallelFor(int n, const std::function<void(int)>& fn);

  private:
    struct Loop {
        const std::function<void(int)>* fn = nullptr;
        int n = 0;
        int next = 0;     // the next item to hand out
        int running = 0;  // items being run
        std::exception_ptr error;
    };

    void WorkerLoop();
    // Hands out the next item of `loop` (with mutex_ held), or false when it has none left; a loop
    // with none left leaves loops_.
    bool Take(Loop* loop, int* item);
    void Remove(Loop* loop);  // from loops_ (mutex_ held)
    // Runs an item taken from `loop` (mutex_ not held) and accounts for it.
    void RunItem(Loop* loop, int item);

    std::vector<std::thread> workers_;
    std::mutex mutex_;
    std::condition_variable wake_;  // a loop has items to hand out, or stopping
    std::condition_variable done_;  // an item finished
    std::vector<Loop*> loops_;      // loops with items left, in order of arrival
    std::size_t turn_ = 0;          // the loop whose item the next worker takes
    bool stop_ = false;
};

}  // namespace surlens
