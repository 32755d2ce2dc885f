/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#ifndef itkSpineRegSurfaceMeshVTK_h
#define itkSpineRegSurfaceMeshVTK_h

// Private to the Visualization module (not installed): VTK stays out of the
// public headers.
#include "itkSpineRegVertebraSurface.h"

#include <vtkPolyData.h>
#include <vtkSmartPointer.h>

namespace itk
{
namespace spinereg
{
/** The triangles of a SurfaceMesh as vtkPolyData (double points, one polygon
 * cell per triangle, same order); shared by the surface writer and the
 * off-screen renderer. */
vtkSmartPointer<vtkPolyData>
SurfaceMeshToPolyData(const SurfaceMesh & mesh);
} // namespace spinereg
} // namespace itk

#endif
