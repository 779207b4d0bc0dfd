// Fast DDS (as in the PyPI ROS wheels): DomainParticipant::set_listener(nullptr), the first step of
// rmw_fastrtps's destroy_participant, called while a discovery callback of that participant runs.
// A correct wait returns once the callback is done (here after 1 s); built against glibc 2.17
// (no pthread_cond_clockwait), libstdc++'s wait_until(steady_clock::time_point::max()) becomes a
// negative system-clock deadline that pthread_cond_timedwait refuses without releasing the mutex,
// so the caller spins holding the mutex that the callback needs to finish. Built and run by
// dds_close_deadlock.sh; prints two JSON lines (that deadline and its answer; the set_listener call).
#include <fastdds/dds/domain/DomainParticipant.hpp>
#include <fastdds/dds/domain/DomainParticipantFactory.hpp>
#include <fastdds/dds/domain/DomainParticipantListener.hpp>

#include <pthread.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <chrono>
#include <cstdio>
#include <ctime>
#include <thread>

using namespace eprosima::fastdds::dds;

static std::atomic<bool> in_callback{false};
static std::atomic<bool> callback_done{false};

struct SlowListener : public DomainParticipantListener
{
    void on_participant_discovery(DomainParticipant*, eprosima::fastdds::rtps::ParticipantDiscoveryStatus,
                                  const eprosima::fastdds::rtps::ParticipantBuiltinTopicData&, bool&) override
    {
        if (in_callback.exchange(true))
        {
            return;
        }
        std::this_thread::sleep_for(std::chrono::seconds(1));   // a callback still running at close
        callback_done = true;
    }
};

// What libstdc++'s wait_until(steady_clock::time_point::max()) hands pthread_cond_timedwait where it has no
// pthread_cond_clockwait: the deadline moved onto the system clock (it overflows), and the answer.
static void print_fallback_deadline()
{
    using namespace std::chrono;
    auto atime = time_point<steady_clock>::max();
    auto system_atime = system_clock::now() + duration_cast<system_clock::duration>(atime - steady_clock::now());
    auto whole = time_point_cast<seconds>(system_atime);
    timespec deadline{static_cast<time_t>(whole.time_since_epoch().count()),
                      static_cast<long>(duration_cast<nanoseconds>(system_atime - whole).count())};
    pthread_mutex_t mutex = PTHREAD_MUTEX_INITIALIZER;
    pthread_cond_t condition = PTHREAD_COND_INITIALIZER;
    pthread_mutex_lock(&mutex);
    int code = pthread_cond_timedwait(&condition, &mutex, &deadline);
    pthread_mutex_unlock(&mutex);
    printf("{\"fallback_deadline\": [%lld, %ld], \"pthread_cond_timedwait\": \"%s\"}\n",
           static_cast<long long>(deadline.tv_sec), deadline.tv_nsec,
           code == EINVAL ? "EINVAL" : code == ETIMEDOUT ? "ETIMEDOUT" : "other");
}

static double cpu_seconds(clockid_t clock)
{
    timespec t;
    clock_gettime(clock, &t);
    return t.tv_sec + t.tv_nsec * 1e-9;
}

int main()
{
    print_fallback_deadline();
    SlowListener listener;
    auto* factory = DomainParticipantFactory::get_instance();
    DomainParticipant* closing = factory->create_participant(97, PARTICIPANT_QOS_DEFAULT, &listener);
    DomainParticipant* other = factory->create_participant(97, PARTICIPANT_QOS_DEFAULT);
    auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(10);
    while (!in_callback && std::chrono::steady_clock::now() < deadline)
    {
        std::this_thread::sleep_for(std::chrono::milliseconds(1));
    }
    if (!in_callback)
    {
        printf("{\"error\": \"no discovery callback within 10 s\"}\n");
        return 1;
    }
    clockid_t caller_clock;
    pthread_getcpuclockid(pthread_self(), &caller_clock);
    auto start = std::chrono::steady_clock::now();
    std::thread watchdog([&] {
        std::this_thread::sleep_for(std::chrono::seconds(5));
        double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
        printf("{\"set_listener_returned\": false, \"waited_s\": %.2f, \"caller_cpu_s\": %.2f, "
               "\"callback_finished_sleeping\": %s}\n", wall, cpu_seconds(caller_clock),
               callback_done ? "true" : "false");
        fflush(stdout);
        _exit(2);
    });
    watchdog.detach();
    ReturnCode_t code = closing->set_listener(nullptr);
    double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    printf("{\"set_listener_returned\": true, \"return_code\": %d, \"waited_s\": %.2f, \"caller_cpu_s\": %.2f}\n",
           static_cast<int>(code), wall, cpu_seconds(caller_clock));
    factory->delete_participant(other);
    factory->delete_participant(closing);
    return 0;
}
