/* The embedded OSQP workspaces compiled into the module (tools/generate_osqp.py writes them and
 * their table, osqp_workspaces.c, into the build folder). C, included from C and C++. */
#ifndef DOWNSTEP_TSC_CORE_OSQP_WORKSPACES_H
#define DOWNSTEP_TSC_CORE_OSQP_WORKSPACES_H

#include <stddef.h>

#include "osqp_api_types.h"

#ifdef __cplusplus
extern "C" {
#endif

/* One global of a generated workspace: its whole state is the bytes of all its globals. */
typedef struct {
  void* ptr;
  size_t size;
} TscOsqpRegion;

/* A generated workspace: the dense QP with n variables and m = n + 9 n_feet rows. */
typedef struct {
  int n_feet;
  int n;
  int m;
  OSQPSolver* solver;
  const TscOsqpRegion* regions;
  const int* n_regions;
} TscOsqpWorkspace;

extern const TscOsqpWorkspace tsc_osqp_workspaces[];
extern const int tsc_osqp_n_workspaces;

#ifdef __cplusplus
}
#endif

#endif /* DOWNSTEP_TSC_CORE_OSQP_WORKSPACES_H */
