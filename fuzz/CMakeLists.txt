# fuzz/: one libFuzzer target per input parser (docs/reliability.md, "Fuzzing").
#  - AUXFT_FUZZ=ON (clang, scripts/fuzz.sh): fuzz_<target>, linked with libFuzzer,
#    ASan and UBSan; the libraries carry -fsanitize=fuzzer-no-link (top CMakeLists).
#  - a test build (AUXFT_BUILD_TESTS, also beside AUXFT_FUZZ): fuzz_replay_<target>, the same LLVMFuzzerTestOneInput
#    with replay_main.cpp, run by ctest (fuzz.replay.<target>, label fuzz) over
#    fuzz/corpus/<target> and fuzz/regressions/<target>, so every input that
#    once crashed stays guarded without clang.
set(AUXFT_FUZZ_TARGETS
    safetensors checkpoint_meta npy openimages_csv yolo_labels data_yaml
    oracle_manifest oracle_shard_header personalize_store onnx torch_pickle serve_request)

set(fuzz_libs_safetensors auxft_nn)
set(fuzz_libs_checkpoint_meta auxft_nn)
set(fuzz_libs_npy auxft_core)
set(fuzz_libs_openimages_csv auxft_datasets)
set(fuzz_libs_yolo_labels auxft_data)
set(fuzz_libs_data_yaml auxft_data)
set(fuzz_libs_oracle_manifest auxft_oracle)
set(fuzz_libs_oracle_shard_header auxft_oracle)
set(fuzz_libs_personalize_store auxft_personalize)
set(fuzz_libs_onnx auxft_export)
set(fuzz_libs_torch_pickle auxft_nn)
set(fuzz_libs_serve_request auxft_serve)

# Both kinds where both are on (build-san: the sanitizer suite runs the replay
# ctests, scripts/fuzz.sh runs the fuzzers).
function(auxft_fuzz_executable exe t)
  target_include_directories(${exe} PRIVATE ${PROJECT_SOURCE_DIR})
  target_compile_definitions(${exe} PRIVATE AUXFT_FUZZ_TABLES_DIR="${PROJECT_SOURCE_DIR}/data/tables")
  target_link_libraries(${exe} PRIVATE ${fuzz_libs_${t}})
endfunction()

foreach(t IN LISTS AUXFT_FUZZ_TARGETS)
  if(AUXFT_FUZZ)
    add_executable(fuzz_${t} fuzz_${t}.cpp)
    target_compile_options(fuzz_${t} PRIVATE -fsanitize=fuzzer)
    target_link_options(fuzz_${t} PRIVATE -fsanitize=fuzzer)
    auxft_fuzz_executable(fuzz_${t} ${t})
  endif()
  if(AUXFT_BUILD_TESTS)
    add_executable(fuzz_replay_${t} fuzz_${t}.cpp replay_main.cpp)
    auxft_fuzz_executable(fuzz_replay_${t} ${t})
    add_test(NAME fuzz.replay.${t}
             COMMAND fuzz_replay_${t} ${CMAKE_CURRENT_SOURCE_DIR}/corpus/${t} ${CMAKE_CURRENT_SOURCE_DIR}/regressions/${t})
    set_tests_properties(fuzz.replay.${t} PROPERTIES LABELS fuzz ENVIRONMENT OMP_WAIT_POLICY=PASSIVE)
  endif()
endforeach()
