# The documentation checks itself (check_docs.py, standard-library Python):
# relative links in README.md, docs/, Examples/, Testing/, Modules/ and
# Wrapping/ pages must resolve; no page or source may name a specification
# that is not in the repository or a path of the development machine; no page
# may cite a commit hash or a machine load as evidence. No build dependency.
# SpineReg.Docs.CheckerCatchesOldResultsPage checks the checker: on bad_page.md
# (the old results page, which cited commits and loads, plus two lines) it must
# report every kind of problem.
if(NOT BUILD_TESTING OR NOT EXISTS /usr/bin/python3)
  return()
endif()
add_test(NAME SpineReg.Docs.LinksAndEvidence
  COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/check_docs.py ${PROJECT_SOURCE_DIR})
set_tests_properties(SpineReg.Docs.LinksAndEvidence PROPERTIES LABELS "docs")
add_test(NAME SpineReg.Docs.CheckerCatchesOldResultsPage
  COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/check_docs.py ${PROJECT_SOURCE_DIR}
          --self-test ${CMAKE_CURRENT_SOURCE_DIR}/bad_page.md docs/results.md)
set_tests_properties(SpineReg.Docs.CheckerCatchesOldResultsPage PROPERTIES LABELS "docs")
