#include "renderer/thread_pool.h"

#include <algorithm>

#include "renderer/cores.h"

namespace surlens {

ThreadPool::ThreadPool(int threads) {
    if (threads <= 0) threads = UsableCoreCount();
    for (int i = 1; i < threads; ++i) workers_.emplace_back([this] { WorkerLoop(); });
}

ThreadPool::~ThreadPool() {
    {
        std::lock_guard<std::mutex> lock(mutex_);
        stop_ = true;
    }
    wake_.notify_all();
    for (auto& t : workers_) t.join();
}

void ThreadPool::Remove(Loop* loop) {
    const auto it = std::find(loops_.begin(), loops_.end(), loop);
    if (it == loops_.end()) return;
    const auto at = static_cast<std::size_t>(it - loops_.begin());
    loops_.erase(it);
    if (turn_ > at) --turn_;
}

bool ThreadPool::Take(Loop* loop, int* item) {
    if (loop->next >= loop->n) return false;
    *item = loop->next++;
    if (loop->next >= loop->n) Remove(loop);
    ++loop->running;
    return true;
}

void ThreadPool::RunItem(Loop* loop, int item) {
    std::exception_ptr error;
    try {
        (*loop->fn)(item);
    } catch (...) {
        error = std::current_exception();
    }
    {
        std::lock_guard<std::mutex> lock(mutex_);
        if (error) {
            if (!loop->error) loop->error = error;
            loop->n = loop->next;  // skip the items not handed out yet
            Remove(loop);
        }
        --loop->running;
    }
    done_.notify_all();
}

void ThreadPool::WorkerLoop() {
    for (;;) {
        Loop* loop = nullptr;
        int item = 0;
        {
            std::unique_lock<std::mutex> lock(mutex_);
            wake_.wait(lock, [&] { return stop_ || !loops_.empty(); });
            if (stop_) return;
            if (turn_ >= loops_.size()) turn_ = 0;
            loop = loops_[turn_];
            ++turn_;  // the next worker takes the next loop's item
            Take(loop, &item);
        }
        RunItem(loop, item);
    }
}

void ThreadPool::ParallelFor(int n, const std::function<void(int)>& fn) {
    if (n <= 0) return;
    Loop loop;
    loop.fn = &fn;
    loop.n = n;
    {
        std::lock_guard<std::mutex> lock(mutex_);
        loops_.push_back(&loop);
    }
    wake_.notify_all();
    for (;;) {
        int item = 0;
        {
            std::lock_guard<std::mutex> lock(mutex_);
            if (!Take(&loop, &item)) break;
        }
        RunItem(&loop, item);
    }
    std::exception_ptr err;
    {
        std::unique_lock<std::mutex> lock(mutex_);
        done_.wait(lock, [&] { return loop.running == 0; });
        err = loop.error;
    }
    if (err) std::rethrow_exception(err);
}

}  // namespace surlens
