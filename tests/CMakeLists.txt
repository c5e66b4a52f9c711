# Every Vulkan test runs with the Khronos validation layer and synchronization validation
# on; tests/support fails a test on any validation message.
add_subdirectory(shaders)
add_library(jaguar_test_support STATIC support/vulkan_test.cpp support/primitives.cpp)
target_link_libraries(jaguar_test_support PUBLIC jaguar_runtime jaguar_test_shaders jaguar_tool_shaders GTest::gtest)

set(JAGUAR_TEST_ENV "JAGUAR_VK_VALIDATION=1;JAGUAR_PIPELINE_CACHE=${CMAKE_BINARY_DIR}/pipeline-cache")

function(jaguar_add_test_suite name)
  cmake_parse_arguments(ARG "" "" "SOURCES;LIBS" ${ARGN})
  add_executable(${name} ${ARG_SOURCES})
  target_link_libraries(${name} PRIVATE jaguar_test_support GTest::gtest_main ${ARG_LIBS})
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES ENVIRONMENT "${JAGUAR_TEST_ENV}")
endfunction()

# One executable per folder, from every test_*.cpp in it.
file(GLOB JAGUAR_RUNTIME_TEST_SOURCES CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/runtime/test_*.cpp")
file(GLOB JAGUAR_PIPELINE_TEST_SOURCES CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/pipeline/test_*.cpp")
jaguar_add_test_suite(jaguar_runtime_tests SOURCES ${JAGUAR_RUNTIME_TEST_SOURCES} LIBS jaguar_pipeline)
jaguar_add_test_suite(jaguar_pipeline_tests SOURCES ${JAGUAR_PIPELINE_TEST_SOURCES} LIBS jaguar_pipeline jaguar_synth VLFeat::vl)
file(GLOB JAGUAR_RETRIEVAL_TEST_SOURCES CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/retrieval/test_*.cpp")
jaguar_add_test_suite(jaguar_retrieval_tests SOURCES ${JAGUAR_RETRIEVAL_TEST_SOURCES} LIBS jaguar_retrieval jaguar_synth)
file(GLOB JAGUAR_RECOGNITION_TEST_SOURCES CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/recognition/test_*.cpp")
jaguar_add_test_suite(jaguar_recognition_tests SOURCES ${JAGUAR_RECOGNITION_TEST_SOURCES}
  LIBS jaguar_recognition jaguar_index_builder jaguar_synth)
file(GLOB JAGUAR_INDEX_BUILDER_TEST_SOURCES CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/index_builder/test_*.cpp")
jaguar_add_test_suite(jaguar_index_builder_tests SOURCES ${JAGUAR_INDEX_BUILDER_TEST_SOURCES}
  LIBS jaguar_index_builder jaguar_synth VLFeat::vl)
file(GLOB JAGUAR_HOST_TEST_SOURCES CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/host/test_*.cpp")
jaguar_add_test_suite(jaguar_host_tests SOURCES ${JAGUAR_HOST_TEST_SOURCES} LIBS jaguar_host jaguar_synth PkgConfig::HTTPLIB)
add_subdirectory(synth)
file(GLOB JAGUAR_TOOLS_TEST_SOURCES CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/tools/test_*.cpp")
jaguar_add_test_suite(jaguar_tools_tests SOURCES ${JAGUAR_TOOLS_TEST_SOURCES}
  LIBS jaguar_eval jaguar_tool_queries jaguar_client jaguar_synth jaguar_recognition)

# The programs as a user runs them, validation on: they fail on any validation message,
# and jaguar-demo fails when the Vulkan and CPU blurs disagree. A program run to fail passes
# only with a non-zero exit status (not a crash) and its message (support/expect_output.sh),
# so that a missing fixture or another failure fails the test.
set(JAGUAR_EXPECT_FAILURE bash ${CMAKE_CURRENT_SOURCE_DIR}/support/expect_output.sh fails)
set(JAGUAR_EXPECT_SUCCESS bash ${CMAKE_CURRENT_SOURCE_DIR}/support/expect_output.sh succeeds)
add_test(NAME tools.demo COMMAND jaguar-demo --width 200 --height 150 --repeats 2)
add_test(NAME tools.demo_cpu_only COMMAND jaguar-demo --backend cpu --repeats 1)
add_test(NAME tools.runtime_bench COMMAND jaguar-runtime-bench --size-mib 4 --repeats 3 --batch 10)
add_test(NAME tools.info COMMAND ${JAGUAR_EXPECT_SUCCESS} "spatial re-ranking +device" $<TARGET_FILE:jaguar-info>)
add_test(NAME tools.info_bad_device COMMAND ${JAGUAR_EXPECT_FAILURE}
  "JAGUAR_VK_DEVICE=\"no-such-device\" matches no Vulkan device" $<TARGET_FILE:jaguar-info>)
add_test(NAME tools.no_vulkan_loader COMMAND ${JAGUAR_EXPECT_FAILURE} "no Vulkan loader found.*install libvulkan1"
  $<TARGET_FILE:jaguar-demo> --repeats 1)
add_test(NAME tools.bad_option COMMAND ${JAGUAR_EXPECT_FAILURE} "--width: Value 3 not in range 16 to 4096"
  $<TARGET_FILE:jaguar-demo> --width 3)
# Every program says its version.
foreach(program jaguar-server jaguar-index jaguar-recognize jaguar-eval jaguar-bench jaguar-client jaguar-info
                jaguar-demo jaguar-demo-data jaguar-synth jaguar-eval-features jaguar-eval-objects jaguar-runtime-bench)
  add_test(NAME tools.version_${program} COMMAND ${JAGUAR_EXPECT_SUCCESS} "^${program} ${PROJECT_VERSION}$"
    $<TARGET_FILE:${program}> --version)
endforeach()
set_tests_properties(tools.demo tools.demo_cpu_only tools.runtime_bench PROPERTIES
  ENVIRONMENT "${JAGUAR_TEST_ENV}")
# Judged by exit code: a PASS_REGULAR_EXPRESSION would make CTest ignore it.
set_tests_properties(tools.info PROPERTIES ENVIRONMENT "${JAGUAR_TEST_ENV}")
set_tests_properties(tools.info_bad_device PROPERTIES
  ENVIRONMENT "${JAGUAR_TEST_ENV};JAGUAR_VK_DEVICE=no-such-device")
set_tests_properties(tools.no_vulkan_loader PROPERTIES
  ENVIRONMENT "JAGUAR_VK_LOADER=/nonexistent/libvulkan.so.1")
add_test(NAME tools.bench_match COMMAND jaguar-bench match --query-count 200 --train 200 --repeats 2)
set_tests_properties(tools.bench_match PROPERTIES ENVIRONMENT "${JAGUAR_TEST_ENV}")
add_test(NAME tools.bench_sift COMMAND jaguar-bench sift --resolutions 160x213 --repeats 1)
set_tests_properties(tools.bench_sift PROPERTIES ENVIRONMENT "${JAGUAR_TEST_ENV}")
add_test(NAME tools.bench_encode COMMAND jaguar-bench encode --generated 5 --query-count 1 --repeats 1 --dims 16 --components 4)
add_test(NAME tools.bench_gmm COMMAND jaguar-bench gmm --rows 3000 --dims 8 --components 4 --iterations 3)
set_tests_properties(tools.bench_encode PROPERTIES ENVIRONMENT "${JAGUAR_TEST_ENV}")
add_test(NAME tools.bench_search COMMAND jaguar-bench search --sizes 300,1000 --query-count 20 --dims 64
  --exact-queries 2 --flann-checks 32)
set_tests_properties(tools.bench_search PROPERTIES ENVIRONMENT "${JAGUAR_TEST_ENV}")
# jaguar-index as a user runs it, on images jaguar-demo writes: build (device), info, verify,
# remove, add back, and the refusals (duplicate id, unknown id, missing folder).
set(JAGUAR_INDEX_TEST_DIR "${CMAKE_BINARY_DIR}/index-test")
add_test(NAME tools.index_images COMMAND jaguar-demo --width 320 --height 240 --repeats 1
  --out ${JAGUAR_INDEX_TEST_DIR}/images)
add_test(NAME tools.index_build COMMAND jaguar-index build --images ${JAGUAR_INDEX_TEST_DIR}/images
  --out ${JAGUAR_INDEX_TEST_DIR}/test.jgi --pca-dims 16 --components 4 --lsh-tables 4)
add_test(NAME tools.index_info COMMAND jaguar-index info ${JAGUAR_INDEX_TEST_DIR}/test.jgi)
add_test(NAME tools.index_verify COMMAND jaguar-index verify ${JAGUAR_INDEX_TEST_DIR}/test.jgi)
add_test(NAME tools.index_add_duplicate COMMAND ${JAGUAR_EXPECT_FAILURE} "duplicate id \"frame\""
  $<TARGET_FILE:jaguar-index> add ${JAGUAR_INDEX_TEST_DIR}/test.jgi ${JAGUAR_INDEX_TEST_DIR}/images/frame.png)
add_test(NAME tools.index_remove COMMAND jaguar-index remove ${JAGUAR_INDEX_TEST_DIR}/test.jgi frame)
add_test(NAME tools.index_remove_unknown COMMAND ${JAGUAR_EXPECT_FAILURE} "no reference with id \"frame\""
  $<TARGET_FILE:jaguar-index> remove ${JAGUAR_INDEX_TEST_DIR}/test.jgi frame)
# While another process holds the index's writer lock (flock(1) here, a server with updates in
# use), an add that would succeed is refused, and the file is left as it was.
add_test(NAME tools.index_add_while_locked COMMAND flock ${JAGUAR_INDEX_TEST_DIR}/.test.jgi.lock
  ${JAGUAR_EXPECT_FAILURE} "test.jgi is being updated by another process: stop it first"
  $<TARGET_FILE:jaguar-index> add ${JAGUAR_INDEX_TEST_DIR}/test.jgi ${JAGUAR_INDEX_TEST_DIR}/images/frame.png)
add_test(NAME tools.index_add COMMAND jaguar-index add ${JAGUAR_INDEX_TEST_DIR}/test.jgi
  ${JAGUAR_INDEX_TEST_DIR}/images/frame.png)
add_test(NAME tools.index_rate COMMAND ${JAGUAR_EXPECT_SUCCESS} "reference.png: score [0-9]+/100 \\([0-9]+ features"
  $<TARGET_FILE:jaguar-index> rate ${JAGUAR_INDEX_TEST_DIR}/images/reference.png --index ${JAGUAR_INDEX_TEST_DIR}/test.jgi)
set_tests_properties(tools.index_rate PROPERTIES FIXTURES_REQUIRED index_file)
add_test(NAME tools.index_verify_after_updates COMMAND jaguar-index verify ${JAGUAR_INDEX_TEST_DIR}/test.jgi)
add_test(NAME tools.recognize COMMAND jaguar-recognize --index ${JAGUAR_INDEX_TEST_DIR}/test.jgi
  ${JAGUAR_INDEX_TEST_DIR}/images/frame.png ${JAGUAR_INDEX_TEST_DIR}/images/reference.png --json-lines)
add_test(NAME tools.recognize_not_an_image COMMAND ${JAGUAR_EXPECT_FAILURE}
  "CMakeLists.txt: the image does not decode" $<TARGET_FILE:jaguar-recognize>
  --index ${JAGUAR_INDEX_TEST_DIR}/test.jgi ${CMAKE_CURRENT_SOURCE_DIR}/CMakeLists.txt)
add_test(NAME tools.recognize_bad_retry_scale COMMAND ${JAGUAR_EXPECT_FAILURE}
  "--equalised-retry-scales: 2 is outside \\(0, 1\\]" $<TARGET_FILE:jaguar-recognize>
  --index ${JAGUAR_INDEX_TEST_DIR}/test.jgi ${JAGUAR_INDEX_TEST_DIR}/images/frame.png --equalised-retry-scales 1,2)
add_test(NAME tools.recognize_bad_objects COMMAND ${JAGUAR_EXPECT_FAILURE}
  "--objects: objects must be all or a count from 1 to 16, got \"many\"" $<TARGET_FILE:jaguar-recognize>
  --index ${JAGUAR_INDEX_TEST_DIR}/test.jgi ${JAGUAR_INDEX_TEST_DIR}/images/frame.png --objects many)
add_test(NAME tools.recognize_corrupt_index COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/tools/recognize_corrupt_index.sh
  $<TARGET_FILE:jaguar-recognize> ${JAGUAR_INDEX_TEST_DIR}/test.jgi ${JAGUAR_INDEX_TEST_DIR}/images/frame.png)
set_tests_properties(tools.recognize tools.recognize_not_an_image tools.recognize_bad_retry_scale tools.recognize_bad_objects
  tools.recognize_corrupt_index PROPERTIES
  FIXTURES_REQUIRED index_file DEPENDS tools.index_verify_after_updates ENVIRONMENT "${JAGUAR_TEST_ENV}")
add_test(NAME tools.demo_data COMMAND jaguar-demo-data --out ${CMAKE_BINARY_DIR}/demo-data-test --covers 3 --query-of 1 --query-count 4)
# The load test on the demo data: both backends, answers checked against queries.csv (a wrong
# answer or a failed request exits 1).
add_test(NAME tools.demo_index COMMAND jaguar-index build --images ${CMAKE_BINARY_DIR}/demo-data-test/covers
  --out ${CMAKE_BINARY_DIR}/demo-data-test/demo.jgi --backend cpu --pca-dims 16 --components 4 --lsh-tables 4)
add_test(NAME tools.bench_load COMMAND jaguar-bench load --index ${CMAKE_BINARY_DIR}/demo-data-test/demo.jgi
  ${CMAKE_BINARY_DIR}/demo-data-test/queries.csv --clients 1,3 --requests 4 --warmup 1 --require-correct)
set_tests_properties(tools.demo_data PROPERTIES FIXTURES_SETUP demo_data)
set_tests_properties(tools.demo_index PROPERTIES FIXTURES_REQUIRED demo_data FIXTURES_SETUP demo_index)
set_tests_properties(tools.bench_load PROPERTIES FIXTURES_REQUIRED demo_index ENVIRONMENT "${JAGUAR_TEST_ENV}")
add_test(NAME tools.bench_latency COMMAND jaguar-bench latency --index ${CMAKE_BINARY_DIR}/demo-data-test/demo.jgi
  ${CMAKE_BINARY_DIR}/demo-data-test/queries.csv --requests 3 --warmup 1 --resolution 300x400)
add_test(NAME tools.bench_scaling COMMAND jaguar-bench scaling --index ${CMAKE_BINARY_DIR}/demo-data-test/demo.jgi
  ${CMAKE_BINARY_DIR}/demo-data-test/queries.csv --max 2 --requests 2 --backend cpu
  --plot ${CMAKE_BINARY_DIR}/demo-data-test/scaling.png)
# The device's words of a frame against the CPU's (the program fails below 99% alike).
add_test(NAME tools.bench_words COMMAND ${JAGUAR_EXPECT_SUCCESS} "same signatures" $<TARGET_FILE:jaguar-bench> words
  --index ${CMAKE_BINARY_DIR}/demo-data-test/demo.jgi ${CMAKE_BINARY_DIR}/demo-data-test/query.jpg --repeats 2)
set_tests_properties(tools.bench_latency tools.bench_scaling tools.bench_words PROPERTIES FIXTURES_REQUIRED demo_index
  ENVIRONMENT "${JAGUAR_TEST_ENV}")
# jaguar-bench scale on the demo covers: an index of them alone, then with 5 generated covers
# (jaguar-synth), each built by jaguar-index and served by jaguar-server; the demo queries must
# be answered right at both sizes (the table's rows are matched).
add_test(NAME tools.bench_scale COMMAND jaguar-bench scale --references ${CMAKE_BINARY_DIR}/demo-data-test/covers
  --sizes 3,8 --synth-queries 4 --queries ${CMAKE_BINARY_DIR}/demo-data-test/queries.csv
  --work ${CMAKE_BINARY_DIR}/scale-test --json ${CMAKE_BINARY_DIR}/scale-test/scale.json)
set_tests_properties(tools.bench_scale PROPERTIES FIXTURES_REQUIRED demo_data ENVIRONMENT "${JAGUAR_TEST_ENV}"
  PASS_REGULAR_EXPRESSION "\n +3 +0 +[0-9]+ [^\n]* 100\\.0%[^\n]*\n +8 +5 +[0-9]+ [^\n]* 100\\.0% ")
add_test(NAME tools.client_recognize COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/tools/client_recognize.sh
  $<TARGET_FILE:jaguar-server> $<TARGET_FILE:jaguar-client> ${CMAKE_BINARY_DIR}/demo-data-test/demo.jgi
  ${CMAKE_BINARY_DIR}/demo-data-test/query.jpg cover-01)
set_tests_properties(tools.client_recognize PROPERTIES FIXTURES_REQUIRED demo_index)
add_test(NAME tools.client_simulate COMMAND jaguar-client simulate --sessions 3 --json ${CMAKE_BINARY_DIR}/simulate.json)
add_test(NAME tools.server_graceful_shutdown COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/host/graceful_shutdown.sh
  $<TARGET_FILE:jaguar-server> ${CMAKE_BINARY_DIR}/demo-data-test/demo.jgi ${CMAKE_BINARY_DIR}/demo-data-test/query.jpg)
set_tests_properties(tools.server_graceful_shutdown PROPERTIES FIXTURES_REQUIRED demo_index)
add_test(NAME tools.server_demo_page COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/host/demo_page.sh
  $<TARGET_FILE:jaguar-server> ${CMAKE_BINARY_DIR}/demo-data-test/demo.jgi ${CMAKE_BINARY_DIR}/demo-data-test/query.jpg
  cover-01)
set_tests_properties(tools.server_demo_page PROPERTIES FIXTURES_REQUIRED demo_index)
add_test(NAME tools.server_json_log COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/host/json_log.sh
  $<TARGET_FILE:jaguar-server> ${CMAKE_BINARY_DIR}/demo-data-test/demo.jgi ${CMAKE_BINARY_DIR}/demo-data-test/query.jpg)
set_tests_properties(tools.server_json_log PROPERTIES FIXTURES_REQUIRED demo_index)
add_test(NAME tools.server_tls COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/host/tls.sh
  $<TARGET_FILE:jaguar-server> $<TARGET_FILE:jaguar-client> ${CMAKE_BINARY_DIR}/demo-data-test/demo.jgi
  ${CMAKE_BINARY_DIR}/demo-data-test/query.jpg cover-01)
set_tests_properties(tools.server_tls PROPERTIES FIXTURES_REQUIRED demo_index)
add_test(NAME tools.server_tls_needs_key COMMAND ${JAGUAR_EXPECT_FAILURE} "--tls-cert and --tls-key go together"
  $<TARGET_FILE:jaguar-server> --index ${CMAKE_BINARY_DIR}/demo-data-test/demo.jgi --backend cpu --port 0
  --tls-cert ${CMAKE_CURRENT_SOURCE_DIR}/host/tls.sh)
set_tests_properties(tools.server_tls_needs_key PROPERTIES FIXTURES_REQUIRED demo_index)
add_test(NAME tools.server_replicas COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/host/replicas.sh
  ${PROJECT_SOURCE_DIR}/scripts/replicas.sh $<TARGET_FILE:jaguar-server> ${CMAKE_BINARY_DIR}/demo-data-test/demo.jgi
  ${CMAKE_BINARY_DIR}/demo-data-test/query.jpg cover-01 ${CMAKE_BINARY_DIR}/demo-data-test/new-cover.png)
set_tests_properties(tools.server_replicas PROPERTIES FIXTURES_REQUIRED demo_index)
add_test(NAME tools.replicas_refuse_bad_options COMMAND ${JAGUAR_EXPECT_FAILURE} "--replicas must be 1..64, not 0"
  bash ${PROJECT_SOURCE_DIR}/scripts/replicas.sh --index ${CMAKE_CURRENT_SOURCE_DIR}/CMakeLists.txt --replicas 0)
add_test(NAME tools.index_compact COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/host/compact.sh
  $<TARGET_FILE:jaguar-server> $<TARGET_FILE:jaguar-index> ${CMAKE_BINARY_DIR}/demo-data-test/demo.jgi
  ${CMAKE_BINARY_DIR}/demo-data-test/new-cover.png)
set_tests_properties(tools.index_compact PROPERTIES FIXTURES_REQUIRED demo_index)
add_test(NAME tools.server_reload COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/host/reload.sh
  $<TARGET_FILE:jaguar-server> $<TARGET_FILE:jaguar-index> ${CMAKE_BINARY_DIR}/demo-data-test/demo.jgi
  ${CMAKE_BINARY_DIR}/demo-data-test/new-cover.png)
set_tests_properties(tools.server_reload PROPERTIES FIXTURES_REQUIRED demo_index)
add_test(NAME tools.server_config_env COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/host/config_env.sh
  $<TARGET_FILE:jaguar-server> ${CMAKE_BINARY_DIR}/demo-data-test/demo.jgi ${CMAKE_BINARY_DIR}/demo-data-test/query.jpg)
set_tests_properties(tools.server_config_env PROPERTIES FIXTURES_REQUIRED demo_index)
# The systemd unit (naming this build's server) as systemd reads it, and the example config as
# the server reads it (the test's own index, port and host on the command line win).
find_program(SYSTEMD_ANALYZE systemd-analyze)
if(SYSTEMD_ANALYZE)
  add_test(NAME deploy.systemd_unit COMMAND ${SYSTEMD_ANALYZE} verify ${CMAKE_BINARY_DIR}/deploy/test/jaguar-server.service)
endif()
add_test(NAME deploy.example_config COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/host/example_config.sh
  $<TARGET_FILE:jaguar-server> ${CMAKE_BINARY_DIR}/demo-data-test/demo.jgi ${PROJECT_SOURCE_DIR}/deploy/server.toml)
set_tests_properties(deploy.example_config PROPERTIES FIXTURES_REQUIRED demo_index)
add_test(NAME deploy.install COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/host/install.sh ${CMAKE_BINARY_DIR})
add_test(NAME tools.server_missing_index COMMAND ${JAGUAR_EXPECT_FAILURE}
  "--index: File does not exist: /nonexistent/index.jgi" $<TARGET_FILE:jaguar-server> --index /nonexistent/index.jgi)
add_test(NAME tools.index_missing_folder COMMAND ${JAGUAR_EXPECT_FAILURE}
  "no folder or CSV file /nonexistent/folder" $<TARGET_FILE:jaguar-index> build --images /nonexistent/folder
  --out x.jgi)
set_tests_properties(tools.index_images PROPERTIES FIXTURES_SETUP index_images ENVIRONMENT "${JAGUAR_TEST_ENV}")
set_tests_properties(tools.index_build PROPERTIES FIXTURES_REQUIRED index_images FIXTURES_SETUP index_file
  ENVIRONMENT "${JAGUAR_TEST_ENV}")
set_tests_properties(tools.index_info tools.index_verify tools.index_add_duplicate PROPERTIES
  FIXTURES_REQUIRED index_file)
set_tests_properties(tools.index_remove PROPERTIES FIXTURES_REQUIRED index_file
  DEPENDS "tools.index_info;tools.index_verify;tools.index_add_duplicate")
set_tests_properties(tools.index_remove_unknown PROPERTIES FIXTURES_REQUIRED index_file DEPENDS tools.index_remove)
set_tests_properties(tools.index_add_while_locked PROPERTIES FIXTURES_REQUIRED index_file
  DEPENDS tools.index_remove_unknown ENVIRONMENT "${JAGUAR_TEST_ENV}")
set_tests_properties(tools.index_add PROPERTIES FIXTURES_REQUIRED index_file DEPENDS tools.index_add_while_locked
  ENVIRONMENT "${JAGUAR_TEST_ENV}")
set_tests_properties(tools.index_verify_after_updates PROPERTIES FIXTURES_REQUIRED index_file
  DEPENDS tools.index_add)
# jaguar-synth -> jaguar-index -> jaguar-eval on a small generated set (no source photos).
set(JAGUAR_SYNTH_TEST_DIR "${CMAKE_BINARY_DIR}/synth-test")
add_test(NAME tools.synth COMMAND jaguar-synth --out ${JAGUAR_SYNTH_TEST_DIR} --covers 12 --query-count 8
  --preview ${JAGUAR_SYNTH_TEST_DIR}/preview.png)
add_test(NAME tools.synth_index COMMAND jaguar-index build --images ${JAGUAR_SYNTH_TEST_DIR}/covers.csv
  --out ${JAGUAR_SYNTH_TEST_DIR}/synth.jgi --backend cpu --pca-dims 16 --components 4 --lsh-tables 4)
add_test(NAME tools.eval COMMAND jaguar-eval --index ${JAGUAR_SYNTH_TEST_DIR}/synth.jgi
  --queries ${JAGUAR_SYNTH_TEST_DIR}/queries.csv --k 1,3 --resolutions 200x267,400x533
  --json ${JAGUAR_SYNTH_TEST_DIR}/eval.json --csv ${JAGUAR_SYNTH_TEST_DIR}/eval.csv
  --plot ${JAGUAR_SYNTH_TEST_DIR}/eval.png --gallery ${JAGUAR_SYNTH_TEST_DIR}/failures.png
  --references ${JAGUAR_SYNTH_TEST_DIR}/covers.csv --per-query ${JAGUAR_SYNTH_TEST_DIR}/per-query.csv)
# Every object of frames composed from the generated covers (the generated set's index), and
# a requirement the run cannot meet failing with its figures.
add_test(NAME tools.eval_objects COMMAND jaguar-eval-objects --index ${JAGUAR_SYNTH_TEST_DIR}/synth.jgi
  --references ${JAGUAR_SYNTH_TEST_DIR}/covers.csv --frames 6 --max-objects 4 --min-recall 0.8 --min-precision 0.95
  --json ${JAGUAR_SYNTH_TEST_DIR}/objects.json --preview ${JAGUAR_SYNTH_TEST_DIR}/objects.png)
add_test(NAME tools.eval_objects_requirement COMMAND ${JAGUAR_EXPECT_FAILURE} "required 1.000 and 1.000"
  $<TARGET_FILE:jaguar-eval-objects> --index ${JAGUAR_SYNTH_TEST_DIR}/synth.jgi
  --references ${JAGUAR_SYNTH_TEST_DIR}/covers.csv --frames 1 --min-objects 12 --max-objects 12 --resolution 120x160
  --min-recall 1 --min-precision 1)
set_tests_properties(tools.eval_objects tools.eval_objects_requirement PROPERTIES FIXTURES_REQUIRED synth_index
  ENVIRONMENT "${JAGUAR_TEST_ENV}")
# An index without a vocabulary: voting is refused with the fix named, until jaguar-index vocab.
add_test(NAME tools.synth_index_plain COMMAND jaguar-index build --images ${JAGUAR_SYNTH_TEST_DIR}/covers.csv
  --out ${JAGUAR_SYNTH_TEST_DIR}/plain.jgi --backend cpu --pca-dims 16 --components 4 --lsh-tables 4 --no-vocabulary)
add_test(NAME tools.eval_without_vocabulary COMMAND ${JAGUAR_EXPECT_FAILURE}
  "has no vocabulary for --mode voting: add one with jaguar-index vocab" $<TARGET_FILE:jaguar-eval>
  --index ${JAGUAR_SYNTH_TEST_DIR}/plain.jgi --queries ${JAGUAR_SYNTH_TEST_DIR}/queries.csv --k 1 --resolutions 200x267)
add_test(NAME tools.index_vocab COMMAND jaguar-index vocab ${JAGUAR_SYNTH_TEST_DIR}/plain.jgi --vocab-depth 3)
add_test(NAME tools.eval_after_vocab COMMAND ${JAGUAR_EXPECT_SUCCESS} "voting  all" $<TARGET_FILE:jaguar-eval>
  --index ${JAGUAR_SYNTH_TEST_DIR}/plain.jgi --queries ${JAGUAR_SYNTH_TEST_DIR}/queries.csv --k 1 --resolutions 200x267
  --mode voting)
set_tests_properties(tools.synth_index_plain PROPERTIES FIXTURES_REQUIRED synth_set)
set_tests_properties(tools.eval_without_vocabulary PROPERTIES DEPENDS tools.synth_index_plain
  FIXTURES_REQUIRED synth_set)
set_tests_properties(tools.index_vocab PROPERTIES DEPENDS tools.eval_without_vocabulary FIXTURES_REQUIRED synth_set)
set_tests_properties(tools.eval_after_vocab PROPERTIES DEPENDS tools.index_vocab FIXTURES_REQUIRED synth_set)
# jaguar-index merge refuses references whose ids the index already holds (the positive case:
# VotingTest.MergedReferencesAreQuantisedAndRecognised).
add_test(NAME tools.index_merge_duplicate COMMAND ${JAGUAR_EXPECT_FAILURE} "duplicate id \"synth-000000\""
  $<TARGET_FILE:jaguar-index> merge ${JAGUAR_SYNTH_TEST_DIR}/synth.jgi ${JAGUAR_SYNTH_TEST_DIR}/plain.jgi)
set_tests_properties(tools.index_merge_duplicate PROPERTIES FIXTURES_REQUIRED "synth_set;synth_index"
  DEPENDS "tools.eval_after_vocab;tools.eval")
add_test(NAME tools.eval_unknown_label COMMAND ${JAGUAR_EXPECT_FAILURE} "is neither an id nor a name in the index"
  $<TARGET_FILE:jaguar-eval> --index ${JAGUAR_SYNTH_TEST_DIR}/synth.jgi --queries ${CMAKE_BINARY_DIR}/demo-data-test/queries.csv)
set_tests_properties(tools.synth PROPERTIES FIXTURES_SETUP synth_set)
set_tests_properties(tools.synth_index PROPERTIES FIXTURES_REQUIRED synth_set FIXTURES_SETUP synth_index)
set_tests_properties(tools.eval PROPERTIES FIXTURES_REQUIRED synth_index)
set_tests_properties(tools.eval_unknown_label PROPERTIES FIXTURES_REQUIRED "synth_index;demo_data")
# Evaluation programs read ../shared/data, which tests never need: only the error path here.
add_test(NAME tools.eval_features_without_data COMMAND ${JAGUAR_EXPECT_FAILURE} "no folder /nonexistent/homography"
  $<TARGET_FILE:jaguar-eval-features> --data /nonexistent/homography)

# The fuzz target's committed corpus, replayed with this build's compiler (scripts/fuzz.sh runs
# libFuzzer itself on it, with sanitizers).
add_test(NAME fuzz.replay_corpus COMMAND ${JAGUAR_EXPECT_SUCCESS} "inputs ran"
  $<TARGET_FILE:jaguar-fuzz-replay> ${PROJECT_SOURCE_DIR}/fuzz/corpus/request)
