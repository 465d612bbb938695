// assimp appears only in this file.
#include <assimp/Importer.hpp>
#include <assimp/postprocess.h>
#include <assimp/scene.h>

#include <system_error>

#include "pipeline/model/mesh.hpp"
#include "pipeline/types/error.hpp"

namespace binpick {

Mesh load_mesh(const std::filesystem::path& file, double to_mm) {
  const std::string where = file.string();
  std::error_code ec;
  if (!std::filesystem::is_regular_file(file, ec))
    throw make_error(where, "mesh file not found", "Check the path (PLY, STL or OBJ, in mm)");
  Assimp::Importer importer;
  // Drop normals before joining so that STL's per-face normals do not split
  // shared vertices; pre-transform flattens node hierarchies into one frame.
  const aiScene* scene = importer.ReadFile(
      file.string(), aiProcess_Triangulate | aiProcess_DropNormals | aiProcess_JoinIdenticalVertices |
                         aiProcess_PreTransformVertices | aiProcess_SortByPType);
  if (!scene || (scene->mFlags & AI_SCENE_FLAGS_INCOMPLETE))
    throw make_error(where, std::string("cannot read mesh: ") + importer.GetErrorString(),
                     "Use a valid PLY, STL or OBJ file");
  Mesh mesh;
  for (unsigned m = 0; m < scene->mNumMeshes; ++m) {
    const aiMesh* am = scene->mMeshes[m];
    if (!(am->mPrimitiveTypes & aiPrimitiveType_TRIANGLE)) continue;
    const int base = static_cast<int>(mesh.vertices.size());
    for (unsigned i = 0; i < am->mNumVertices; ++i)
      mesh.vertices.emplace_back(to_mm * Eigen::Vector3d(am->mVertices[i].x, am->mVertices[i].y, am->mVertices[i].z));
    for (unsigned i = 0; i < am->mNumFaces; ++i) {
      const aiFace& f = am->mFaces[i];
      if (f.mNumIndices != 3) continue;
      mesh.faces.emplace_back(base + static_cast<int>(f.mIndices[0]), base + static_cast<int>(f.mIndices[1]),
                              base + static_cast<int>(f.mIndices[2]));
    }
  }
  validate_mesh(mesh, where);
  return mesh;
}

}  // namespace binpick
