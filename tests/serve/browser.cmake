# issue 16 item 4: the `auxft serve` page in headless Chromium (Debian's chromium +
# chromium-driver, driven over WebDriver by browser_test.py with python's urllib).
# Included from tests/serve/CMakeLists.txt. serve.browser skips (77) without Chromium;
# serve.page_bytes needs no browser: the served page is byte-for-byte serve/page/.
add_executable(serve_browser_model ${CMAKE_CURRENT_LIST_DIR}/browser_model.cpp)
target_link_libraries(serve_browser_model PRIVATE auxft_nn)
target_include_directories(serve_browser_model PRIVATE ${PROJECT_SOURCE_DIR})

set(AUXFT_BROWSER_TEST_ARGS
    ${CMAKE_CURRENT_LIST_DIR}/browser_test.py --auxft $<TARGET_FILE:auxft>
    --model-writer $<TARGET_FILE:serve_browser_model> --page-dir ${PROJECT_SOURCE_DIR}/serve/page
    --out ${CMAKE_CURRENT_BINARY_DIR})
add_test(NAME serve.browser COMMAND ${AUXFT_PYTHON_EXE} ${AUXFT_BROWSER_TEST_ARGS})
set_tests_properties(serve.browser PROPERTIES LABELS "serve;browser" SKIP_RETURN_CODE 77 TIMEOUT 240)
add_test(NAME serve.page_bytes COMMAND ${AUXFT_PYTHON_EXE} ${AUXFT_BROWSER_TEST_ARGS} --no-browser)
set_tests_properties(serve.page_bytes PROPERTIES LABELS serve TIMEOUT 120)
